"""A batched cohort: several scenes of one kind run as the worlds of one Model (gouge_warp/batch.py),
each into its own run folder, exactly as if each had run alone.

Each member keeps its own Runner (its folder, series, snapshots, checkpoints, summary and
plots) and its own scene; only the stepping is shared. Every world steps with its own time
step, so the members' record intervals differ in steps: each chunk lets every running world take
the steps to its next record, and a world that gets there first waits, frozen (``step_until``:
no detection, force, motion or clock for it), until the last one does; then every member takes
its record (the Runner's own pieces: ``_next_chunk``, ``_after_chunk``, ``_end``). A member whose scene is done
(or stopped at a limit) waits for good, frozen beside the others, until the last one ends or the
ended ones are dropped from the batch (``_shrink``).

A member's checkpoints are those of its single run (its own numbering), so a member stopped at
``max_wall_time_s`` continues alone with ``gouge-warp resume``. A member that blows up (a
non-finite or runaway body, an overlap past the guard: the status word names its body) fails
alone, as it would alone: the members still running are rebuilt into a new batch from their own
arrays (exactly their states: the step is the same arithmetic) and go on. A buffer overflow
names no world and stops the whole batch; the members' folders keep their series so far, and a
sweep reruns them.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from gouge_warp.errors import InstabilityError
from gouge_warp.io.plots import deferred

from .interrupt import StopOnSignal, StopRequest
from .run_folder import RunFolder, refuse_if_busy
from .runner import Runner


class BatchRunner:
    """Runs ``scenes`` (configured scenes of one kind) batched; ``run(outs)`` returns their
    summaries in order (a failed member's entry is the exception it raised)."""

    def __init__(self, scenes, progress: bool | None = None):
        if not scenes:
            raise ValueError("a batched cohort needs at least one scene")
        names = {s.name for s in scenes}
        if len(names) != 1:
            raise ValueError(f"the scenes of a batch must be of one kind, got {sorted(names)}")
        self.runners = [Runner(s, progress=False) for s in scenes]
        self.progress = progress

    def build(self) -> None:
        """Each member's own build (model, start, controls), then the shared Model, State,
        Control and Simulator, and each scene's views of them."""
        for r in self.runners:
            r._t_start = time.perf_counter()
            r._check_writers()
            r.build()
        scenes = [r.scene for r in self.runners]
        self._assemble(list(range(len(scenes))), [s.state for s in scenes], [s.control.host_arrays() for s in scenes])

    def _assemble(self, members: list[int], states, controls) -> None:
        """The shared Model, Simulator, State and Control of ``members`` (runner indices), from
        their own States and Control host arrays; each member's scene gets its views."""
        from gouge_warp.batch import WorldState, batch_models, batch_state, world_control
        from gouge_warp.simulator import Simulator

        scenes = [self.runners[k].scene for k in members]
        self.members = list(members)  # world w of the batch is runner members[w]
        self.model = batch_models([s.model for s in scenes])
        self.sim = Simulator(self.model, dt=[s.sim.dt for s in scenes],
                             check_interval=scenes[0].config["check_interval"])
        self.state = batch_state(self.model, states)
        self.control = self.model.control()
        for w, (s, arrays) in enumerate(zip(scenes, controls)):
            own = world_control(self.control, self.model, w)
            own.load_host_arrays(arrays)  # (push copies them into the shared Control)
            s.control = own
            s.state = WorldState(self.model, self.state, w)

    def _without(self, gone: int | None, pending) -> None:
        """Go on with the members still running only (without a world whose step failed, whose
        state is lost, or without the ended ones): a new batch from their views' own arrays,
        which are exactly their states."""
        keep = [k for k in self.members if k in pending and k != gone]
        if not keep:
            return
        states, controls = [], []
        for k in keep:
            s = self.runners[k].scene
            own = s.model.state()
            own.load_arrays(s.state.arrays())
            states.append(own)
            controls.append(s.control.host_arrays())
        self._assemble(keep, states, controls)

    def _failed_world(self, pending) -> int | None:
        """The runner whose world a status failure names (its bad body), None if it names none."""
        from gouge_warp.kernels.types import Status, StatusEntry

        st = self.state.status.numpy()
        if not int(st[StatusEntry.FLAGS]) & int(Status.NONFINITE | Status.RUNAWAY | Status.DEEP_PENETRATION):
            return None
        k = self.members[int(self.model.body_world_np[int(st[StatusEntry.BAD_BODY])])]
        return k if k in pending else None

    def run(self, outs) -> list:
        outs = [Path(o) for o in outs]
        if len(outs) != len(self.runners):
            raise ValueError(f"{len(self.runners)} scenes need as many run folders, got {len(outs)}")
        for out in outs:
            refuse_if_busy(out)
        self.build()  # any failure here leaves no folder behind
        started = []
        try:
            for r, out in zip(self.runners, outs):
                r.folder = RunFolder(out)
                r.folder.claim()
                started.append(r)
                r.steps = 0
                r._open_products(resume=None)
        except BaseException:
            for r in started:
                r.folder.remove_own_files()
            raise
        # one stop request for all members: after Ctrl-C or SIGTERM each stops at its next record
        request = StopRequest()
        for r in self.runners:
            r.stop_request = request
        with StopOnSignal(request):
            if len(self.runners) == 1:
                return self._loop()
            # the members' figures are drawn in other processes while the batch steps on (one
            # core is the stepping's on the CPU); each member's summary.json follows its figures
            with deferred(workers=max(1, min(8, (os.cpu_count() or 2) - 1))):
                return self._loop()

    def _loop(self) -> list:
        from gouge_warp.io.progress import Progress

        results: list = [None] * len(self.runners)
        pending: dict[int, int] = {}  # world -> steps to its next record
        chunk: dict[int, int] = {}  # world -> the length of its current chunk
        live = []
        for k, r in enumerate(self.runners):
            try:
                r._begin()
                n = r._next_chunk()
            except Exception as exc:  # noqa: BLE001 - one member's failure must not lose the others
                self._member_failed(k, exc, results)
                continue
            if n is None:
                results[k] = r._end()
                r.folder.release()
            else:
                pending[k] = chunk[k] = n
                live.append(k)
        bar = Progress(phase=f"{self.runners[0].scene.name} x {len(self.runners)}",
                       disable=None if self.progress is None else not self.progress)
        try:
            while pending:
                # Each running world steps to its next record and waits there, frozen, for the
                # others (an ended world waits for good): one chunk ends at one record of every
                # world. Cutting the chunks at the nearest record of any world instead made them
                # ~4 steps long for 4 tiny discs, each with its status read.
                before = self._world_steps()
                until = before.copy()
                for w, k in enumerate(self.members):
                    if k in pending:
                        until[w] += pending[k]
                self.state.step_until.assign(until.astype(np.int32))
                n = max(pending.values())
                try:
                    try:
                        self.sim.run(self.state, self.control, n)
                    finally:
                        self.model.host.forget()  # (the records read the new state, once for all worlds)
                    for k in pending:
                        pending[k] = 0
                except InstabilityError as exc:
                    # one world blew up: it ends (as it would alone), the others go on without it
                    bad = self._failed_world(pending)
                    if bad is None:
                        raise
                    taken = self._world_steps() - before  # how far each world got
                    for w, k in enumerate(self.members):
                        if k in pending:
                            pending[k] -= int(taken[w])
                    self._member_failed(bad, exc, results)
                    del pending[bad]
                    self._without(bad, pending)
                bar.update(n, info=f"{len(pending)} of {len(self.runners)} worlds running")
                for k in sorted(pending):
                    if pending[k] > 0:
                        continue
                    r = self.runners[k]
                    try:
                        result = r._after_chunk(chunk[k])
                        if result is None:
                            nxt = r._next_chunk()
                            if nxt is not None:
                                pending[k] = chunk[k] = nxt
                                continue
                            result = r._end()
                        results[k] = result
                        r.folder.release()
                    except Exception as exc:  # noqa: BLE001
                        self._member_failed(k, exc, results)
                    del pending[k]
                self._shrink(pending)
        except BaseException as exc:
            # a failure of the shared step (a status flag): every member still running ends here
            for k in list(pending):
                self._member_failed(k, exc, results)
            bar.close()
            if not isinstance(exc, Exception):
                raise
            return results
        bar.close()
        return results

    def _world_steps(self) -> np.ndarray:
        """The steps each world of the batch has taken."""
        return self.state.step_index.numpy().astype(np.int64)

    def _member_failed(self, k: int, exc: BaseException, results: list) -> None:
        r = self.runners[k]
        try:
            r._failed()
        finally:
            r.folder.release()
        results[k] = exc

    def _shrink(self, pending) -> None:
        """Drop the ended members once they hold a quarter of the batch's nodes: an idle world
        costs its share of every launch on the CPU (on a GPU, its threads), and rebuilding the
        batch costs a host copy of the states of those that go on."""
        idle = [w for w, k in enumerate(self.members) if k not in pending]
        if not idle or not pending:
            return
        s = self.model.starts
        idle_nodes = sum(int(s.node[w + 1] - s.node[w]) for w in idle)
        if 4 * idle_nodes >= self.model.n_nodes:
            self._without(None, pending)


def run_batched(scenes, outs, progress: bool | None = None) -> list:
    """Run ``scenes`` as one batch into the folders ``outs``; returns each member's summary (or
    the exception that ended it)."""
    return BatchRunner(scenes, progress).run(outs)
