#!/usr/bin/env bash
# The GPU work of a session, in the few calls of the device tool (see ../shared/gpu/README.md).
# The machine is given back 30 s after a call, so the calls follow each other at once:
#   calls 1-40 (carry .gpu/aN, N = 1, 0, 2..39): mkdir -p /tmp/wparts && cp -r .gpu/aN/* /tmp/wparts/
#   call 41 (carry .gpu/b):  GOUGE_WARP_COMMIT=<sha> bash benchmarks/gpu_session.sh MODE
#   (never `git rev-parse` in a call: the device machine's .git is stale; type the sha from here)
# Warp's GPU build, ~79 MiB, goes over in 40 parts (2.1 MB) since 2026-12-25, when the tree
# reached 60.3 MB (24 parts of 3.5 MB from 2026-12-22 16:10; sixteen, twenty and eight before):
# ../shared/gpu/stage-warp writes two; joined into one file and re-split with
# `split -n 40 -d -a 2 FILE part_` (split cannot size a pipe) into part_00..38 in a1..a39 and
# part_39 in b; the wheels (shapely) go in a0/w, a call of their own. A part call costs ~3 s.
# Every call's carry plus the tree must stay within 64 MiB, and the tree holds the reference
# runs' files: 58.9 MB since the Brazilian and oedometer results of 2026-12-22 (the shear
# reference's docs/results/shear-reference-h100 is 27.5 MB with its run file and final
# checkpoint). With twelve parts (6.9 MB each) a call of 56.5 + 6.9 MB went, one of 56.5 + 10.4
# MB (eight parts) was refused, so keep tree + part under ~63 MB: a part is 3.5 MB now.
#   (`bash benchmarks/gpu_session.sh carry`, here, says whether each call's carry fits first)
#   call 26..:              GOUGE_WARP_COMMIT=<sha> bash benchmarks/gpu_session.sh poll 560
# or, for the reference runs alone: REFS="shear oedometer" REF_WALL=540 ... gpu_session.sh refs
# (SCENE:TAG runs a second case of a scene into TAG-reference; SET_TAG="--set key=value ..." adds
# settings to that run),
# then ... gpu_session.sh resume (same warm machine) to continue them. A partial run of an earlier
# session: call `stage-runs` (carry .gpu/runs), then CONTINUE="shear" ... gpu_session.sh continue
# (NEW="brazilian" starts that reference beside it, RUN_TESTS=1 runs the CUDA tests beside both).
# The lease of 2026-12-22 11:55 (1800 s, an H100): a1, a0, a2..a11 (twelve parts then), then
#   TESTS_T=300 TEST_FILES="tests/test_stability.py tests/test_node_lists.py" CONTINUE="" NEW=shear
#   RUN_TESTS=1 REF_WALL=1650 MAIN_END=545 ... continue; ... resume (MAIN_END=570); ... resume
#   (MAIN_END=330) chained with TP_N="1000 16000 64000 250000" TP_T=110 TP_SAVE=1 COHORT_N=20 ... bench;
#   TP_PLAIN=0 STAGES=1 ... bench; BONDED_N=... bonded twice: the new law's shear reference
#   finished in one 1430 s segment, with the stage profile, cohort and bonded figures beside it.
# The lease of 2026-12-22 14:30 (1800 s, an H100): a1, a0, a2..a15 (sixteen parts then); REFS="oedometer brazilian"
#   REF_WALL=1100 TESTS_T=480 MAIN_END=575 ... refs; ... poll 520 (the Brazilian at 1 mm/s finished
#   in 891 s; the oedometer stopped on the overlap guard at 4.2 %); stop; TP_PLAIN=0 STAGES=1
#   AGREE_CKPT=1 COHORT_N=20 ... bench; TP_COND=1 TP_GRAPH=64 ... bench; FLOOR_N=1000000 ... bonded;
#   then the CUDA tests by file (the whole suite ran over three calls: 109 passed, 2 skipped).
# The leases of 2026-12-25 (an H200, an H100, an H200; RESULTS.md): refs with the oedometer at guard 0.4
#   and the whole CUDA suite (109 passed, 2 skipped in one run); bench with COHORT_PRESET=quick (2.70x);
#   lever (the atomics' bound, CUDA run twice); refs with SET_oedens="--seeds 0..7 --batch 8 --workers 0
#   ..." (the device machine has no dask: --workers 0) and PACK_EXCLUDE="run.h5 damage_map_*"; samples.
# The next lease:
#   1. carry .gpu/s (`gouge-warp sample oedometer|shear --seed 0` here, copied in as *_seed0.npz), then
#      TESTS_T=60 ... samples: the law-bound CUDA case (its import bug fixed after it failed there) and the
#      other machine's samples saved (*_there.npz in logs.tgz), the shear's distance as the minimum image;
#   2. the whole CUDA suite at the new HEAD (TESTS_T=420 ... refs with REFS="" or beside a run);
#   3. the oedometer's seed 0 four times at once from one sample file (REFS="oedometer:r1 oedometer:r2 ..."
#      with each SET_rK="--set sample_file=/tmp/samples/oedometer_seed0.npz --set overlap_fraction=0.4"):
#      the spread that CUDA's atomics alone give at 6 %, against the 8.0 MPa between samples (a sweep
#      cannot do it: cases that differ only in run control have one key);
#   4. the corner-wedge prototype's CUDA cases (TEST_FILES="tests/test_wedge_corner_design.py
#      tests/test_stability.py" ... with -k "cuda and (corner or wedge)");
#   5. the narrowphase lever (a thread per node-list entry), if built, with stage_times before and after.
# Costs measured on an H100
# (RESULTS.md): shear reference 24 min (1430 s under 2bde70f's law; ~15 min under the first law),
# oedometer ~4 min, Brazilian at 1 mm/s ~14 min (both the first law's), each alone; 30 device minutes hold the shear reference with a
# few benchmarks, or the oedometer and the Brazilian together. A later session resumes a run from its packed folder and
# checkpoint: untar both into runs/ and `gouge-warp resume runs/NAME --set max_wall_time_s=...`.
# `main` installs Warp and this tree, checks the CUDA path on a quick Brazilian run (and stops
# there if it fails), measures throughput on an otherwise idle GPU, starts the reference runs
# in the background (setsid: they outlive the call, not the machine), then runs the CUDA tests
# and the restart-tolerance check beside them. Every call ends by copying what the runs have
# written so far to $OUT, so a machine lost mid-way still leaves the partial curves.
set -u
export PYTHONUNBUFFERED=1 MPLBACKEND=Agg GOUGE_WARP_COMMIT=${GOUGE_WARP_COMMIT:-unknown}
OUT=${OUT:-/tmp/out}
LOGS=/tmp/logs   # gathered into $OUT/logs.tgz by pack (at most 8 files come back)
RUNS=/tmp/runs
REF_WALL=${REF_WALL:-1150}  # wall-time limit of each reference run, s (they stop cleanly, resumable)
DEV=${DEV:-cuda}            # DEV=cpu SKIP_SETUP=1 MAIN_END=60 REF_WALL=20 TP_N=200: a dry run here
TP_N=${TP_N:-1000 16000 64000}
TESTS_T=${TESTS_T:-180}      # time limits of the CUDA tests and the restart check, s
RESTART_T=${RESTART_T:-120}  # (REF_WALL=0 skips the reference runs: a short lease)
mkdir -p "$OUT" "$RUNS" "$LOGS"
t_call=$(date +%s)
elapsed() { echo $(( $(date +%s) - t_call )); }
env_on() { export PYTHONPATH=/tmp/pkg:/tmp/gpusite${PYTHONPATH:+:$PYTHONPATH}; }

setup() {
  cat /tmp/wparts/part_* .gpu/b/part_* > /tmp/warp.tar.xz || return 1
  mkdir -p /tmp/gpusite
  python3 -c "import tarfile; tarfile.open('/tmp/warp.tar.xz').extractall('/tmp/gpusite')" || return 1
  # the small wheels the machine lacks (shapely): in .gpu/a0/w (a1/w from the eight-part split
  # until 2026-12-22), in .gpu/b/wheels before it; at least one of the two must be there
  local wheels
  wheels=$(ls /tmp/wparts/w/*.whl .gpu/b/wheels/*.whl 2>/dev/null)
  [ -n "$wheels" ] || { echo "setup: no wheels in /tmp/wparts/w or .gpu/b/wheels"; return 1; }
  python3 -m pip install -q --no-index --no-deps --target /tmp/gpusite $wheels || return 1
}

install_tree() {  # the package-dir mapping of pyproject.toml, by copying (no pip, no .git there)
  rm -rf /tmp/pkg && mkdir -p /tmp/pkg
  cp -r gouge_warp /tmp/pkg/gouge_warp && cp -r kernels /tmp/pkg/gouge_warp/kernels \
    && cp -r scenarios /tmp/pkg/gouge_warp/scenarios || return 1
  # `python -m` and `python -c` put the working folder first on sys.path, where the source
  # gouge_warp/ (without kernels/ and scenarios/ inside) would shadow the installed one: work
  # from a copy of the tree whose gouge_warp is the installed package.
  # The records that an earlier call of this lease appended to /tmp/tree/benchmarks/results go
  # back into the new copy: rebuilding the copy lost the bench call's throughput and cohort
  # records to the next call's pack on 2026-12-22 (they came home only in the bench call's own
  # logs.tgz).
  rm -rf /tmp/results_kept && { [ -d /tmp/tree/benchmarks/results ] && cp -r /tmp/tree/benchmarks/results /tmp/results_kept; }
  rm -rf /tmp/tree && cp -r . /tmp/tree && rm -rf /tmp/tree/gouge_warp \
    && ln -s /tmp/pkg/gouge_warp /tmp/tree/gouge_warp || return 1
  [ -d /tmp/results_kept ] && cp -r /tmp/results_kept/. /tmp/tree/benchmarks/results/
  cd /tmp/tree
}

cuda_tests() {  # LOGNAME: the CUDA half of the tests (TEST_FILES, default all of tests/), within
  # TESTS_T; -s keeps what the tests print (the cascade comparisons print their round-off reference)
  GOUGE_WARP_TEST_DEVICES=$DEV timeout $TESTS_T python3 -m pytest -q -s -p no:cacheprovider -k cuda \
    --tb=short -rf ${TEST_FILES:-tests/} > "$LOGS/$1.log" 2>&1
  echo "$1 rc=$? at $(elapsed) s"; grep -E "passed|failed|FAILED|apart, round-off" "$LOGS/$1.log" | tail -n 20
}

throughput_run() {  # LOGNAME "EXTRA ARGS" [N...]: the hexagon throughput at TP_N (or the Ns given),
  # not saved unless TP_SAVE=1 (the log is; saved, throughput.json comes back in logs.tgz)
  local n="${3:-$TP_N}" save=--no-save
  [ -n "${TP_SAVE:-}" ] && [ -z "$2" ] && save=""
  timeout ${TP_T:-60} python3 benchmarks/throughput.py --device $DEV --n $n --periodic no --steps 1000 \
    --precision float64 $2 $save > "$LOGS/$1.log" 2>&1
  echo "$1 ${2:+($2) }rc=$? at $(elapsed) s"; grep "N=" "$LOGS/$1.log"
}

progress() {
  for r in "$RUNS"/*/ "$RUNS"/*/case_*/; do
    [ -f "$r/series.csv" ] || continue
    n=$(($(wc -l < "$r/series.csv") - 1))
    state=running; [ -f "$r/summary.json" ] && state=finished
    grep -q "stopped at " "$r/run.log" 2>/dev/null && [ ! -f "$r/summary.json" ] && state=stopped
    echo "$(basename "$r"): $state, $n records, last: $(tail -n 1 "$r/series.csv" | cut -c1-200)"
  done | tee "$LOGS/progress.txt"
}

pack() {  # every run folder without its checkpoints, one archive each, and one of the logs
  for r in "$RUNS"/*/; do
    [ -d "$r" ] || continue  # (no run folder: the glob itself)
    name=$(basename "$r")
    # PACK_EXCLUDE="run.h5 damage_map_*": more left out (an ensemble's members' run files would
    # pass the 16 MiB that one returned file may hold)
    ex=(--exclude=checkpoints); for e in ${PACK_EXCLUDE:-}; do ex+=("--exclude=$e"); done
    tar -czf "$OUT/$name.tgz" -C "$RUNS" "${ex[@]}" "$name" 2>/dev/null
  done
  for f in throughput restart_tolerance speed_vs_error cohort device_agreement; do
    cp "benchmarks/results/$f.json" "$LOGS/" 2>/dev/null
  done
  cp "$RUNS"/*.log "$RUNS"/*.out benchmarks/results/speed_vs_error_brazilian.png "$LOGS/" 2>/dev/null
  tar -czf "$OUT/logs.tgz" -C /tmp logs
  ls -la "$OUT"
}

pack_checkpoints() {  # the newest checkpoint of each unfinished run, to resume it elsewhere
  for r in "$RUNS"/*-reference; do
    [ -f "$r/summary.json" ] && continue
    c=$(ls -t "$r"/checkpoints/* 2>/dev/null | head -n 1)
    [ -n "$c" ] && tar -czf "$OUT/$(basename "$r")-checkpoint.tgz" -C "$RUNS" "$(basename "$r")/checkpoints/$(basename "$c")"
  done
  ls -la "$OUT"
}

wait_until() {  # $1: seconds since the call started; returns early once no reference run is running
  while [ "$(elapsed)" -lt "$1" ]; do
    # (resumed runs count too: the resume mode returned at once on the H200 when only "run" did)
    if ! pgrep -f "gouge_warp (run|resume|sweep)" >/dev/null && ! pgrep -f "speed_vs_error" >/dev/null; then break; fi
    sleep 10
  done
}

start_sweeps() {
  for sw in ${SWEEPS:-}; do
    pgrep -f "gouge_warp sweep .*$sw" >/dev/null && continue  # (still going, from an earlier call)
    setsid nohup bash -c "python3 -m gouge_warp sweep scenarios/studies/$sw.toml --device $DEV --workers 0 \
      --batch 8 --out $RUNS/$sw --quiet > $RUNS/$sw.out 2>&1" < /dev/null > /dev/null 2>&1 &
  done
}

# (no default mode: a bare `bash benchmarks/gpu_session.sh`, meant as a no-op, ran `main` on
# 2026-12-22 and restarted the shear and oedometer references over the call's own runs)
case "${1:-}" in
  stop)
    # the background reference runs and studies of earlier calls, stopped (SIGTERM: each writes
    # its checkpoint and stops cleanly); the patterns end in a bracket so that pkill -f does not
    # match this shell's own command line, which holds them (a plain `pkill -f speed_vs_error`
    # in a call's command killed that call, 2026-12-22)
    pkill -f "gouge_warp (ru[n]|resum[e]|swee[p])"; pkill -f "speed_vs_erro[r]"; sleep 5
    pgrep -af "gouge_warp (ru[n]|resum[e]|swee[p])" || echo "no reference run left" ;;
  main)
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$LOGS/gpu.txt" 2>&1
    [ -n "${SKIP_SETUP:-}" ] || setup > "$LOGS/setup.log" 2>&1 || { cat "$LOGS/setup.log"; exit 1; }
    install_tree && env_on
    python3 -c "import warp as wp; wp.init(); print(wp.get_cuda_devices())" >> "$LOGS/setup.log" 2>&1
    python3 -c "import gouge_warp.kernels, gouge_warp.scenarios.shear, matplotlib, tqdm, shapely, h5py" \
      >> "$LOGS/setup.log" 2>&1 || { cat "$LOGS/setup.log"; exit 1; }
    echo "setup done at $(elapsed) s"
    # 1. the CUDA path, end to end (compiles the kernels for sm_90 on the way)
    timeout 240 python3 -m gouge_warp run brazilian --device $DEV --set vtk=false --out "$RUNS/brazilian-quick" \
      --quiet > "$LOGS/brazilian.log" 2>&1
    rc=$?; echo "brazilian quick rc=$rc at $(elapsed) s"
    if [ $rc -ne 0 ]; then tail -n 60 "$LOGS/brazilian.log"; pack; exit 1; fi
    # 2. throughput on the idle GPU (before anything else shares it)
    timeout 200 python3 benchmarks/throughput.py --device $DEV --n $TP_N --periodic no --steps 2000 \
      > "$LOGS/throughput.log" 2>&1
    echo "throughput rc=$? at $(elapsed) s"; grep "N=" "$LOGS/throughput.log"
    # 3. the reference runs, in the background
    # (the shear reference alone; the oedometer reference, then the Brazilian speed-vs-error study on
    # the reference disc, one after the other beside it)
    ref() { echo "python3 -m gouge_warp run $1 --device $DEV --set vtk=false --set checkpoint_every_s=60" \
      "--set max_wall_time_s=$REF_WALL --out $RUNS/$1-reference --quiet > $RUNS/$1.out 2>&1"; }
    [ "$REF_WALL" -gt 0 ] && setsid nohup bash -c "$(ref shear)" < /dev/null > /dev/null 2>&1 &
    [ "$REF_WALL" -gt 0 ] && setsid nohup bash -c "$(ref oedometer); python3 benchmarks/speed_vs_error.py --scene brazilian --preset quick \
      --device $DEV --work $RUNS/sve > $RUNS/sve.log 2>&1; touch $RUNS/sve.done" < /dev/null > /dev/null 2>&1 &
    sleep 2; echo "reference runs started at $(elapsed) s"
    # 4. the CUDA half of the tests and the restart tolerance, beside them
    GOUGE_WARP_TEST_DEVICES=$DEV timeout $TESTS_T python3 -m pytest -q -p no:cacheprovider -k cuda \
      --continue-on-collection-errors tests/ > "$LOGS/tests.log" 2>&1
    echo "tests rc=$? at $(elapsed) s"; tail -n 15 "$LOGS/tests.log"
    timeout $RESTART_T python3 benchmarks/restart_tolerance.py --device $DEV > "$LOGS/restart.log" 2>&1
    echo "restart tolerance rc=$? at $(elapsed) s"; tail -n 14 "$LOGS/restart.log"
    wait_until "${MAIN_END:-560}"
    progress; pack ;;
  refs)
    # REFS="shear oedometer": set up (unless already there), check the CUDA tests of this tree,
    # start the named reference runs in the background with max_wall_time_s = REF_WALL and
    # checkpoints every 60 s, wait, and pack them with their newest checkpoint (a later call's
    # `resume` mode continues them on the same warm machine; a later session resumes them from
    # the packed checkpoint).
    if ! PYTHONPATH=/tmp/gpusite python3 -c "import warp" 2>/dev/null; then
      setup > "$LOGS/setup.log" 2>&1 || { cat "$LOGS/setup.log"; exit 1; }
    fi
    install_tree && env_on
    for r in ${REFS:-shear oedometer}; do
      # SCENE or SCENE:TAG (a second run of the same scene, in TAG-reference); SET_TAG (or SET_SCENE)
      # adds settings, e.g. REFS="oedometer oedometer:oedguard04" SET_oedguard04="--set overlap_fraction=0.4"
      sc=${r%%:*}; tag=${r#*:}
      p=""; [ "$sc" = brazilian ] && p="--preset reference"
      x="SET_$tag"; p="$p ${!x:-}"
      setsid nohup bash -c "python3 -m gouge_warp run $sc $p --device $DEV --set vtk=false --set checkpoint_every_s=60 \
        --set max_wall_time_s=$REF_WALL --out $RUNS/$tag-reference --quiet > $RUNS/$tag.out 2>&1" < /dev/null > /dev/null 2>&1 &
    done
    sleep 2; echo "reference runs started at $(elapsed) s"
    GOUGE_WARP_TEST_DEVICES=$DEV timeout $TESTS_T python3 -m pytest -q -p no:cacheprovider -k cuda tests/ \
      > "$LOGS/tests.log" 2>&1
    echo "tests rc=$? at $(elapsed) s"; tail -n 5 "$LOGS/tests.log"
    wait_until "${MAIN_END:-560}"
    progress; pack; pack_checkpoints ;;
  resume)
    # NEW="brazilian": also start these reference runs afresh, beside the resumed ones
    cd /tmp/tree 2>/dev/null; env_on
    for r in "$RUNS"/*-reference; do
      [ -d "$r/checkpoints" ] || continue
      [ -f "$r/summary.json" ] && continue
      # (a run started by an earlier call may still be going: its wall-time limit outlives a call)
      pgrep -f "gouge_warp (run|resume) .*$(basename "$r")" >/dev/null && continue
      setsid nohup bash -c "python3 -m gouge_warp resume $r --set device=$DEV --set checkpoint_every_s=60 --set max_wall_time_s=$REF_WALL --quiet \
        >> $r.out 2>&1" < /dev/null > /dev/null 2>&1 &
    done
    for r in ${NEW:-}; do
      p=""; [ "$r" = brazilian ] && p="--preset reference"
      x="SET_$r"; p="$p ${!x:-}"
      setsid nohup bash -c "python3 -m gouge_warp run $r $p --device $DEV --set vtk=false --set checkpoint_every_s=60 \
        --set max_wall_time_s=$REF_WALL --out $RUNS/$r-reference --quiet > $RUNS/$r.out 2>&1" < /dev/null > /dev/null 2>&1 &
    done
    start_sweeps
    # RUN_TESTS=1 (TEST_FILES="tests/test_x.py ..."): CUDA tests beside the runs, inside this
    # call's MAIN_END, which counts from this script's start (a test command chained before the
    # script is not counted, and ran a call into its limit before it packed, 2026-12-22)
    [ -n "${RUN_TESTS:-}" ] && cuda_tests tests_resume
    sleep 2; wait_until "${MAIN_END:-560}"
    progress; pack; pack_checkpoints ;;
  check|tests|bench|bonded)
    # a short lease: set up, the CUDA tests of this tree, a quick throughput; nothing in the
    # background. `tests` stops after the tests and `bench` skips them (on a machine that may be
    # taken back mid-call, two shorter calls each bring their results home). `bonded`: the
    # loaded bonded packing (#14's 1e6 bonded subgrains; BONDED_N) and the bandwidth floor
    # (benchmarks/bandwidth_floor.py; FLOOR_N), its own call: a 1e6 build takes a minute or two.
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$LOGS/gpu.txt" 2>&1
    if ! PYTHONPATH=/tmp/gpusite python3 -c "import warp" 2>/dev/null; then
      setup > "$LOGS/setup.log" 2>&1 || { cat "$LOGS/setup.log"; exit 1; }
    fi
    install_tree && env_on
    echo "setup done at $(elapsed) s"
    if [ "$1" = check ] || [ "$1" = tests ]; then
      GOUGE_WARP_TEST_DEVICES=$DEV timeout $TESTS_T python3 -m pytest -q -p no:cacheprovider -k cuda tests/ \
        > "$LOGS/tests.log" 2>&1
      echo "tests rc=$? at $(elapsed) s"; tail -n 12 "$LOGS/tests.log"
    fi
    if [ "$1" = check ] || [ "$1" = bench ]; then
      # (TP_PLAIN=0 skips the plain table, for a second call; TP_N_VAR: the Ns of the variants)
      [ "${TP_PLAIN:-1}" = 0 ] || throughput_run throughput ""
      # TP_COND=1: the same with the rebuild's launches in a conditional graph node (#14: do they pay?)
      [ -n "${TP_COND:-}" ] && throughput_run throughput_cond "--conditional on" "${TP_N_VAR:-$TP_N}"
      # TP_GRAPH=64: the same with 64 steps per captured graph (16 by default)
      [ -n "${TP_GRAPH:-}" ] && throughput_run throughput_graph "--graph-steps $TP_GRAPH" "${TP_N_VAR:-$TP_N}"
      # STAGES=1: each stage's time on the reference gouge's real state (the committed reference's
      # final checkpoint), on the quick disc, and on 20 tiny discs batched against one
      # (benchmarks/stage_times.py; #14's and #15's profile)
      if [ -n "${STAGES:-}" ]; then
        { timeout 120 python3 benchmarks/stage_times.py --run docs/results/shear-reference-h100 --device $DEV \
            --steps 200 --repeats 200
          timeout 60 python3 benchmarks/stage_times.py --scene brazilian --device $DEV --steps 2000 --repeats 500
          # the cohort's batched step against one disc's (#15: ~91 us, an estimate, against 65 us on an H100)
          timeout 120 python3 benchmarks/stage_times.py --scene brazilian --preset tiny --n-worlds 1 20 --device $DEV \
            --steps 2000 --repeats 200
        } > "$LOGS/stages.log" 2>&1
        echo "stages at $(elapsed) s"; grep "N=" "$LOGS/stages.log"
      fi
      # COHORT_N=20: a batched Brazilian cohort against one by one (benchmarks/cohort.py);
      # COHORT_PRESET=quick: of the main job's disc, which steps longer between its records
      if [ -n "${COHORT_N:-}" ]; then
        timeout ${COHORT_T:-150} python3 benchmarks/cohort.py --scene brazilian --preset ${COHORT_PRESET:-tiny} --n-worlds $COHORT_N \
          --device $DEV ${COHORT_SET:-} > "$LOGS/cohort.log" 2>&1
        echo "cohort rc=$? at $(elapsed) s"; tail -n 4 "$LOGS/cohort.log"
      fi
    fi
    # AGREE_CKPT=1: the reference gouge's final checkpoint stepped 40 000 steps on this device,
    # sampled every 2000 (benchmarks/checkpoint_agreement.py; the samples come back in logs.tgz, to
    # compare with the same command's CPU samples: `... compare cpu.npz cuda.npz`)
    if [ -n "${AGREE_CKPT:-}" ]; then
      timeout ${AGREE_CKPT_T:-120} python3 benchmarks/checkpoint_agreement.py step docs/results/shear-reference-h100 \
        --device $DEV --steps 40000 --every 2000 --out "$LOGS/$DEV-shear-ref.npz" > "$LOGS/checkpoint_agreement.log" 2>&1
      echo "checkpoint agreement rc=$? at $(elapsed) s"; tail -n 1 "$LOGS/checkpoint_agreement.log"
    fi
    if [ "$1" = bonded ]; then
      timeout ${BONDED_T:-300} python3 benchmarks/throughput.py --device $DEV --case bonded \
        --n ${BONDED_N:-1000 16000 250000 1000000} --steps 1000 --precision float64 > "$LOGS/throughput_bonded.log" 2>&1
      echo "throughput bonded rc=$? at $(elapsed) s"; grep "N=" "$LOGS/throughput_bonded.log"
      timeout ${FLOOR_T:-240} python3 benchmarks/bandwidth_floor.py --device $DEV --case packing bonded brazilian \
        --n ${FLOOR_N:-250000 1000000} > "$LOGS/bandwidth_floor.log" 2>&1
      echo "bandwidth floor rc=$? at $(elapsed) s"; grep -E "N=|bandwidth" "$LOGS/bandwidth_floor.log"
      cp benchmarks/results/throughput.json benchmarks/results/bandwidth_floor.json "$LOGS/" 2>/dev/null  # (in logs.tgz)
    fi
    pack ;;
  stage-runs)
    # carry .gpu/runs (the newest checkpoint and run file of each partial reference run, kept out
    # of git): park them for `continue` (the tree and Warp's parts leave no room beside them)
    mkdir -p /tmp/carry && cp .gpu/runs/* /tmp/carry/ && ls -la /tmp/carry ;;
  continue)
    # CONTINUE="shear": each partial reference run of an earlier session, rebuilt from its folder
    # in docs/results/NAME-reference-partial (or -gpu-partial) plus the checkpoint and run file
    # that stage-runs parked, resumed with max_wall_time_s = REF_WALL in the background; then like
    # resume. (The shear's has CPU segments since 2026-12-18: it resumes anywhere, abfe169.)
    if ! PYTHONPATH=/tmp/gpusite python3 -c "import warp" 2>/dev/null; then
      setup > "$LOGS/setup.log" 2>&1 || { cat "$LOGS/setup.log"; exit 1; }
    fi
    install_tree && env_on
    for name in ${CONTINUE-shear}; do  # (CONTINUE="" continues nothing)
      r="$RUNS/$name-reference"
      # (the first of the two folders that holds a checkpoint: since 2026-12-22 the shear's
      # -partial is the old law's run, without one, and -gpu-partial the inside-test law's)
      src=docs/results/$name-reference-partial
      [ -d "$src/checkpoints" ] || src=docs/results/$name-reference-gpu-partial
      if [ ! -d "$r/checkpoints" ] && [ -d "$src/checkpoints" ] && [ -f "$src/run.h5" ]; then
        # (since 2026-12-18 the partial folder on main holds its newest checkpoint and run file:
        # a checkpoint kept only in the git-ignored .gpu/runs was lost with its checkout)
        cp -r "$src" "$r" && chmod -R u+w "$r" && echo "$name: from $src ($(ls "$r/checkpoints"))"
      fi
      if [ ! -d "$r/checkpoints" ]; then
        mkdir -p "$r" && cp "$src"/* "$r/" \
          && tar -xzf /tmp/carry/$name-reference-checkpoint.tgz -C "$RUNS" \
          && cp /tmp/carry/$name-reference-run.h5 "$r/run.h5" && chmod -R u+w "$r" \
          || { rm -rf "$r"; echo "no staged $name run: added to NEW"; NEW="${NEW:-} $name"; continue; }
      fi
      pgrep -f "gouge_warp (run|resume) .*$name-reference" >/dev/null && continue  # still going
      setsid nohup bash -c "python3 -m gouge_warp resume $r --set device=$DEV --set checkpoint_every_s=60 --set max_wall_time_s=$REF_WALL --quiet \
        >> $r.out 2>&1" < /dev/null > /dev/null 2>&1 &
    done
    # NEW="brazilian": also start these reference runs afresh beside them (as in resume)
    for r in ${NEW:-}; do
      p=""; [ "$r" = brazilian ] && p="--preset reference"
      setsid nohup bash -c "python3 -m gouge_warp run $r $p --device $DEV --set vtk=false --set checkpoint_every_s=60 \
        --set max_wall_time_s=$REF_WALL --out $RUNS/$r-reference --quiet > $RUNS/$r.out 2>&1" < /dev/null > /dev/null 2>&1 &
    done
    # SWEEPS="brazilian_loading_rate_reference": these studies (scenarios/studies/NAME.toml) batched
    # on this device in the background, into $RUNS/NAME (a later call's `resume` reruns what has
    # not finished, unless it is still going)
    start_sweeps
    # AGREE=1: the quick Brazilian disc and the small shear on this device, one after the other, to
    # compare with the same runs on the CPU (benchmarks/device_agreement.py; timing does not matter;
    # the CPU's are in benchmarks/results/agreement/, made at f7c31e6, whose physics c981a34 keeps
    # bit for bit on the CPU: compare_paths)
    if [ -n "${AGREE:-}" ]; then
      setsid nohup bash -c "python3 -m gouge_warp run brazilian --device $DEV --set vtk=false \
        --out $RUNS/$DEV-brazilian-quick --quiet > $RUNS/agree.out 2>&1; python3 -m gouge_warp run shear \
        --preset small --device $DEV --set vtk=false --out $RUNS/$DEV-shear-small --quiet >> $RUNS/agree.out 2>&1" \
        < /dev/null > /dev/null 2>&1 &
    fi
    sleep 2
    # RUN_TESTS=1: the CUDA tests beside the runs (their log comes back in logs.tgz); RESTART=1:
    # then the CUDA restart tolerance (benchmarks/restart_tolerance.py)
    [ -n "${RUN_TESTS:-}" ] && cuda_tests tests
    if [ -n "${RESTART:-}" ]; then
      timeout $RESTART_T python3 benchmarks/restart_tolerance.py --device $DEV > "$LOGS/restart.log" 2>&1
      echo "restart tolerance rc=$? at $(elapsed) s"; tail -n 14 "$LOGS/restart.log"
    fi
    wait_until "${MAIN_END:-560}"
    progress; pack; pack_checkpoints ;;
  lever)
    # #14's gather lever, bounded before it is built: each case's stages with the law's force
    # atomics compiled out beside the law itself (stage_times.py --law-bound), on the idle card;
    # then CUDA's run-to-run determinism: the same scene run twice at once (the atomics' order is
    # the only thing that differs), their series compared record by record
    if ! PYTHONPATH=/tmp/gpusite python3 -c "import warp" 2>/dev/null; then
      setup > "$LOGS/setup.log" 2>&1 || { cat "$LOGS/setup.log"; exit 1; }
    fi
    install_tree && env_on
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$LOGS/gpu.txt" 2>&1
    timeout ${LEVER_T:-150} python3 benchmarks/stage_times.py --device $DEV --run docs/results/shear-reference-h100 \
      --steps 200 --repeats 200 --law-bound > "$LOGS/lever_gouge.log" 2>&1
    echo "gouge rc=$? at $(elapsed) s"; grep "N=" "$LOGS/lever_gouge.log"
    timeout ${LEVER_T:-150} python3 benchmarks/stage_times.py --device $DEV --scene brazilian --steps 2000 \
      --repeats 500 --law-bound > "$LOGS/lever_disc.log" 2>&1
    echo "quick disc rc=$? at $(elapsed) s"; grep "N=" "$LOGS/lever_disc.log"
    timeout ${LEVER_T:-150} python3 benchmarks/stage_times.py --device $DEV --scene bonded --n ${LEVER_N:-1000000} \
      --steps 3000 --repeats 20 --law-bound > "$LOGS/lever_bonded.log" 2>&1
    echo "bonded rc=$? at $(elapsed) s"; grep "N=" "$LOGS/lever_bonded.log"
    for sc in ${TWICE:-brazilian:tiny oedometer:small}; do
      name=${sc%%:*}; preset=${sc#*:}
      for copy in a b; do
        timeout ${TWICE_T:-200} python3 -m gouge_warp run $name --preset $preset --device $DEV --set vtk=false \
          --out "$RUNS/twice-$name-$copy" --quiet > "$LOGS/twice-$name-$copy.log" 2>&1 &
      done
      wait
      python3 - "$RUNS/twice-$name-a/series.csv" "$RUNS/twice-$name-b/series.csv" <<'PY'
import sys
a, b = (open(p).read().splitlines() for p in sys.argv[1:3])
n = min(len(a), len(b))
first = next((k for k in range(n) if a[k] != b[k]), None)
print(f"{sys.argv[1]}: {len(a)} and {len(b)} lines;",
      "identical" if first is None and len(a) == len(b) else f"first differing line {first}: {a[first] if first is not None else ''} | {b[first] if first is not None else ''}")
PY
    done
    pack ;;
  samples)
    # Does the GPU machine regenerate this machine's samples, and does a run from the file get
    # the file's bodies there? (first a call with carry .gpu/s: mkdir -p /tmp/samples && cp
    # .gpu/s/*.npz /tmp/samples/; the .npz are this machine's `gouge-warp sample ...` output)
    if ! PYTHONPATH=/tmp/gpusite python3 -c "import warp" 2>/dev/null; then
      setup > "$LOGS/setup.log" 2>&1 || { cat "$LOGS/setup.log"; exit 1; }
    fi
    install_tree && env_on
    for f in /tmp/samples/*.npz; do
      echo "== $(basename "$f")"
      timeout ${SAMPLE_T:-150} python3 benchmarks/sample_agreement.py "$f" --device $DEV \
        --json "$LOGS/$(basename "$f" .npz)_agreement.json" --save-regenerated "$LOGS/$(basename "$f" .npz)_there.npz" \
        2>&1 | grep -v "^Module\|^Warp\|^   "
    done
    GOUGE_WARP_TEST_DEVICES=$DEV timeout ${TESTS_T} python3 -m pytest -q -p no:cacheprovider -k "cuda and law_bound" \
      tests/test_batch.py > "$LOGS/tests_law_bound.log" 2>&1
    echo "law-bound test rc=$? at $(elapsed) s"; tail -n 2 "$LOGS/tests_law_bound.log"
    pack ;;
  carry)
    # here, before a lease: the tree's tracked and untracked-not-ignored bytes plus each carried
    # part, against the ~63e6 bytes known to go (66.8e6 was refused on 2026-12-22, 63.4e6 went)
    tree=$(git ls-files -co --exclude-standard -z | xargs -0 du -cb 2>/dev/null | awk 'END {print $1}')
    for d in .gpu/a* .gpu/b; do
      [ -d "$d" ] || continue
      part=$(du -sb "$d" | cut -f1); total=$((tree + part))
      verdict=ok; [ "$total" -gt 63000000 ] && verdict="OVER: split Warp into more parts"
      echo "$d: tree $tree + $part = $total bytes: $verdict"
    done ;;
  poll)
    cd /tmp/tree 2>/dev/null; env_on
    wait_until "${2:-560}"
    progress; pack ;;
  *) echo "usage: gpu_session.sh main|stop|refs|resume|check|tests|bench|bonded|stage-runs|continue|poll [seconds]|carry"; exit 2 ;;
esac
