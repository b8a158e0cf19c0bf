#!/usr/bin/env bash
# make test: colcon test over every package, then pytest tests/ (multi-node and end-to-end).
# Prints one summary line and exits non-zero on any failure, error, or a run with no tests.
set -uo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=/dev/null
source scripts/env.sh
export QT_QPA_PLATFORM=offscreen PYTHONUNBUFFERED=1
rm -rf build/*/test_results log/test-*.xml

echo "== colcon test (unit, node and lint tests of each package)"
colcon test --event-handlers console_cohesion+ --return-code-on-test-failure \
  --pytest-args -p no:cacheprovider --timeout=600 > log/colcon-test.txt 2>&1
colcon_rc=$?
grep -E "^(Starting|Finished|Failed)|passed|failed|error" log/colcon-test.txt | grep -vE "^\s*$" | tail -40
colcon test-result --all --verbose > log/colcon-test-result.txt 2>&1
tail -n 25 log/colcon-test-result.txt

echo "== pytest tests/ (multi-node and end-to-end; one process per file, so no rclpy state is shared)"
tests_rc=0
mkdir -p log/tests
rm -f log/tests/*.xml
for file in tests/test_*.py; do
  name=$(basename "$file" .py)
  python -m pytest "$file" -p no:cacheprovider --timeout=900 -q -o junit_family=xunit2 \
    --junitxml="log/tests/$name.xml" > "log/tests/$name.txt" 2>&1
  rc=$?
  printf '%-45s %s\n' "$name" "$(tail -n 1 "log/tests/$name.txt")"
  if [ "$rc" -ne 0 ]; then
    tests_rc=1
    grep -E "^(FAILED|ERROR)" "log/tests/$name.txt" | head -20
  fi
done

summary=$(python - <<'PY'
import glob, xml.etree.ElementTree as ET
passed = failed = skipped = 0
for path in glob.glob('build/*/pytest.xml') + glob.glob('build/*/test_results/**/*.xml', recursive=True) + glob.glob('log/tests/*.xml'):
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        continue
    for suite in ([root] if root.tag == 'testsuite' else root.iter('testsuite')):
        t = int(suite.get('tests', 0)); f = int(suite.get('failures', 0)) + int(suite.get('errors', 0)); s = int(suite.get('skipped', 0))
        passed += t - f - s; failed += f; skipped += s
print(f'{passed} passed, {failed} failed, {skipped} skipped')
PY
)
echo "== summary (colcon test + tests/)"
echo "$summary"
if [ "$colcon_rc" -ne 0 ] || [ "$tests_rc" -ne 0 ]; then
  echo "make test: FAILED (colcon test rc=$colcon_rc, pytest tests/ rc=$tests_rc; see log/)" >&2
  exit 1
fi
case "$summary" in 0\ passed*) echo "make test: no test ran" >&2; exit 1;; esac
exit 0
