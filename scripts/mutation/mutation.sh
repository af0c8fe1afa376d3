#!/usr/bin/env bash
# Mutation testing of the core (geometry, estimators, fusion, evaluation, sim noise, config) with
# mutmut: each mutant is a small change to one expression; the tests must fail on it ("killed").
# Too slow for CI (hours on 2 cores): run it by hand. The modules and the test selection are in
# pyproject.toml ([tool.mutmut]); the score and the accepted survivors are in docs/testing.md.
#
#   scripts/mutation/mutation.sh                      # the whole core (resumes an interrupted run)
#   scripts/mutation/mutation.sh 'scanbot.fusion.*'   # re-check these mutants only (mutmut name globs)
#   FRESH=1 scripts/mutation/mutation.sh              # start over
#   RECHECK='scanbot.sim.*' scripts/mutation/mutation.sh   # limit pass 2 to these mutants
set -euo pipefail
cd "$(dirname "$0")/../.."
VENV=${VENV:-.venv}
PY=$VENV/bin/python
$PY -c "import mutmut" 2>/dev/null || $PY -m pip install -q 'mutmut>=3.3'
export CI=1 MUJOCO_GL=egl
if [ "${FRESH:-0}" = 1 ]; then rm -rf mutants; fi
# pass 1: mutmut, each mutant's covering tests in a child forked from a server (see pyproject.toml)
nice -n 19 "$VENV/bin/mutmut" run --max-children "${JOBS:-2}" "$@" || true
"$VENV/bin/mutmut" results --all true > mutants/results.txt
# pass 2: every mutant pass 1 did not kill (or never reached) again, in a fresh interpreter with
# today's tests: code that runs at import is never mutated in mutmut's forked children, and pass 1
# lets some mutants through that their tests fail on (docs/testing.md); resumes, so an interrupted
# pass goes on, and an interrupted pass 1 leaves the rest to it
$PY scripts/mutation/mutation_recheck.py mutants/results.txt --out mutants/recheck.txt --jobs "${JOBS:-2}" \
    --modules "${RECHECK:-scanbot.*}"
$PY scripts/mutation/mutation_report.py mutants/results.txt --recheck mutants/recheck.txt
