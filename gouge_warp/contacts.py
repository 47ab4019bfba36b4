"""Contacts: the broadphase grid, the committed contact history (slots) and this step's
candidates, on the model's device.

Owned by a State (``state.contacts``): the grid and the slots are part of what a step reads,
so checkpoints hold them; the candidates are rewritten by every narrowphase before anything
reads them, so they are not. Contact history is keyed per node: ``slots`` entries of node i
are ``[i * slots, (i + 1) * slots)``, one per partner body (see kernels/narrowphase.py).

- ``slot_*``: the history the law committed at the end of the last step;
- ``candidate_*``: what the narrowphase found this step (and carried over from the slots);
- ``cell_*``, ``build_q``, ``rebuild_flag``: the uniform grid of segments and its skin state;
- ``node_list_*``: each node's candidate segments, taken from its cell at the grid's build.
"""

from __future__ import annotations

from .declared import Field, allocate, host_arrays, load_host_arrays
from .kernels.broadphase import grid_struct
from .kernels.data import fill, structs_for
from .kernels.narrowphase import candidates_struct

# the fields sized by the grid's cells: a model with another cell layout cannot load them
GRID_CELL_FIELDS = ("cell_count", "cell_items")

FIELDS = (
    # the grid (rebuilt rarely: its lists are history)
    Field("build_q", "vec3", "n_bodies", "m, m, rad", "body poses at the last grid build", init="model:body_q0"),
    Field("cell_count", "int32", "n_cells", "1", "segments listed per cell (counts past the capacity)"),
    Field("cell_items", "int32", "n_cell_items", "1", "segment ids, cell_capacity per cell"),
    Field("rebuild_flag", "int32", "n_worlds", "1", "1: rebuild the world's grid in this step (a fresh state builds it)",
          init=1),
    Field("rebuild_any", "int32", "one", "1", "1: some world rebuilds its grid in this step (raised by the "
          "broadphase check from the worlds' flags, lowered at the end of the step)", checkpoint=False),
    # Each node's own candidate list, made from its cell at every rebuild (kernels/broadphase.py):
    # derived from the grid and the poses of its build, so not checkpointed; a restored State
    # makes it again from those (State.load_arrays).
    Field("node_list_count", "int32", "n_nodes", "1", "segments in the node's list; -1: none, the node reads its "
          "whole cell", init=-1, checkpoint=False),
    Field("node_list_items", "int32", "n_node_items", "1", "segment ids, node_list_capacity per node",
          checkpoint=False),
    Field("rebuild_count", "int32", "n_worlds", "1", "grid rebuilds of each world in this State's life (a batch's "
          "per-world count; the status word's REBUILDS is the checkpointed one)", checkpoint=False),
    # committed history
    Field("slot_partner", "int32", "n_slots", "1", "partner body of each slot, -1 empty (bonds pre-filled)",
          init="model:slot_partner0"),
    Field("slot_tangential", "scalar", "n_slots", "m", "elastic tangential gap of a free contact"),
    Field("slot_bond", "int32", "n_slots", "1", "intact bond of the slot, -1 none", init="model:slot_bond0"),
    Field("slot_fn", "scalar", "n_slots", "N/m", "last normal force, compression positive"),
    Field("slot_ft", "scalar", "n_slots", "N/m", "last tangential force"),
    Field("slot_lc", "scalar", "n_slots", "m", "last contact length (0: the slot carried no force)"),
    Field("slot_gap", "scalar", "n_slots", "m", "last gap (a deep jump from it is a far side, not a contact)"),
    Field("slot_wedge", "int32", "n_slots", "1", "the half of P's segments a free contact's length leaves out, "
          "whose penetrating part is a wedge penalty: 1 previous, 2 next, 0 none", missing_ok=True),
    # this step's candidates (scratch)
    Field("candidate_partner", "int32", "n_slots", "1", "partner body found this step, -1 none", init=-1,
          checkpoint=False),
    Field("candidate_segment", "int32", "n_slots", "1", "partner segment (its first node)", checkpoint=False),
    Field("candidate_gap", "scalar", "n_slots", "m", "signed gap, negative for overlap", checkpoint=False),
    Field("candidate_normal", "vec2", "n_slots", "1", "the segment's outward normal", checkpoint=False),
    Field("candidate_arm_b", "vec2", "n_slots", "m", "projection point relative to the partner's centroid",
          checkpoint=False),
    Field("candidate_xi", "scalar", "n_slots", "m", "projection's distance along the segment", checkpoint=False),
    Field("candidate_tangential", "scalar", "n_slots", "m", "tangential gap carried from the slot",
          checkpoint=False),
    Field("candidate_lc", "scalar", "n_slots", "m", "contact length carried by a loaded contact, else 0",
          checkpoint=False),
    Field("candidate_bond", "int32", "n_slots", "1", "intact bond carried from the slot, -1 none", init=-1,
          checkpoint=False),
    Field("candidate_wedge", "int32", "n_slots", "1", "wedge half carried with the contact length", checkpoint=False),
    Field("candidate_score", "scalar", "n_slots", "m", "|gap| plus the facing tie-break", checkpoint=False),
)


class Contacts:
    """The grid, slots and candidates of one State (see the module docstring and FIELDS)."""

    FIELDS = FIELDS

    def __init__(self, model):
        self.model = model
        allocate(self, FIELDS, model)
        self._data: dict = {}

    # -- the structs the kernels take (built once: they only reference these arrays) ----------
    def grid_data(self):
        if "grid" not in self._data:
            m = self.model
            Grid, _ = grid_struct(m.precision)
            self._data["grid"] = fill(
                Grid(), layout=m.grid_layout, n_cells=m.n_cells, capacity=m.cell_capacity, cell_world=m.cell_world,
                cell_count=self.cell_count, cell_items=self.cell_items, build_q=self.build_q,
                list_capacity=m.node_list_capacity, list_count=self.node_list_count,
                list_items=self.node_list_items,
                rebuild_flag=self.rebuild_flag, rebuild_any=self.rebuild_any, rebuild_count=self.rebuild_count)
        return self._data["grid"]

    def slots_data(self):
        if "slots" not in self._data:
            self._data["slots"] = fill(
                structs_for(self.model.precision).Slots(), partner=self.slot_partner, tangential=self.slot_tangential,
                bond=self.slot_bond, fn=self.slot_fn, ft=self.slot_ft, lc=self.slot_lc, gap=self.slot_gap,
                wedge=self.slot_wedge)
        return self._data["slots"]

    def candidates_data(self):
        if "candidates" not in self._data:
            self._data["candidates"] = fill(
                candidates_struct(self.model.precision)(), partner=self.candidate_partner,
                segment=self.candidate_segment, gap=self.candidate_gap, normal=self.candidate_normal,
                arm_b=self.candidate_arm_b, xi=self.candidate_xi, tangential=self.candidate_tangential,
                lc=self.candidate_lc, bond=self.candidate_bond, wedge=self.candidate_wedge,
                score=self.candidate_score)
        return self._data["candidates"]

    # -- checkpoints --------------------------------------------------------------------------
    def arrays(self):
        return host_arrays(self, FIELDS)

    def load_arrays(self, arrays, new_grid: bool = False) -> None:
        """The checkpointed fields from host arrays; with ``new_grid``, all but the grid's cells
        (another cell layout: the caller has the grid rebuilt)."""
        fields = tuple(f for f in FIELDS if f.name not in GRID_CELL_FIELDS) if new_grid else FIELDS
        load_host_arrays(self, fields, arrays)
