#!/usr/bin/env bash
# `etac tune` and `etac compile --schedules` on the tiny model:
# 1. tune with a small budget (also timing the mullapudi2016 autoscheduler
#    per kernel) and check schedules.json (format, knob values among their
#    candidates, timings);
# 2. move every knob of the database off its default (the last candidate),
#    so the compiled library really runs non-default schedules, compile with
#    it, check manifest.json says which kernels used tuned schedules, and
#    compare the library's trajectory with PyTorch at text lengths 24 and 41;
# 3. bad databases and an unrunnable --target: exit 1, one line naming the
#    file and the problem, nothing written.
# usage: tune_tiny.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
expect_error="$py $repo/tests/lit/Inputs/expect_error.py"
fresh_work "$work"

for t in 24 41; do
  export_model "tiny-t$t" --config tiny --text-len "$t"
done

"$etac" tune tiny-t24/model.onnx -o schedules.json --budget-seconds 15 --dim text_len=24 --autoschedule mullapudi2016
"$py" - schedules.json <<'EOF'
import json, sys
db = json.load(open(sys.argv[1]))
assert db["generator"] == "etac tune" and db["format"] == 1, db.get("format")
assert db["target"].startswith("x86-64-linux") or db["target"].startswith("arm-64-linux"), db["target"]
assert db["dims"] == {"text_len": 24}, db["dims"]
ks = db["kernels"]
assert ks, "no kernel tuned"
assert len(ks) + db["kernels_untried"] + db["kernels_without_knobs"] == db["kernels_in_model"]
for k in ks:
    assert k["key"] and k["op"] and k["calls"] >= 1, k
    assert k["default_ms"] > 0 and 0 < k["tuned_ms"] <= k["default_ms"] * 1.0001, k
    for name, v in k["knobs"].items():
        assert v in k["candidates"][name], (k["key"], name, v)
    assert k["autoscheduler_timing"]["name"] == "mullapudi2016"
print(f"schedules.json: {len(ks)} of {db['kernels_in_model']} kernels tuned, "
      f"{sum(k['tuned_ms'] < k['default_ms'] for k in ks)} faster than their default; ok")
EOF

# Every knob off its default; the autoscheduler choice (if tuning made one) kept.
"$py" - schedules.json forced.json <<'EOF'
import json, sys
db = json.load(open(sys.argv[1]))
moved = 0
for k in db["kernels"]:
    for name, cands in k["candidates"].items():
        k["knobs"][name] = cands[-1]
        moved += 1
assert moved, "no knob to move"
json.dump(db, open(sys.argv[2], "w"), indent=1)
EOF
"$etac" compile tiny-t24/model.onnx -o out --name tiny --schedules forced.json 2>compile.err
cat compile.err | grep -v '^etac compile: \[' || true
grep -q "kernels use tuned schedules from forced.json" compile.err
"$py" - forced.json out/manifest.json <<'EOF'
import json, sys
db = {k["key"]: k for k in json.load(open(sys.argv[1]))["kernels"]}
man = json.load(open(sys.argv[2]))
assert man["schedules"] == "forced.json"
tuned = [k for k in man["kernels"] if k["schedule_source"] != "default"]
assert tuned, "no kernel used a tuned schedule"
for k in man["kernels"]:
    if k["schedule_key"] in db:
        want = db[k["schedule_key"]]
        assert k["schedule_source"] == want.get("autoscheduler", "tuned"), k
        if k["schedule_source"] == "tuned":
            assert k["knobs"] == want["knobs"], (k["knobs"], want["knobs"])
    else:
        assert k["schedule_source"] == "default", k
print(f"manifest.json: {len(tuned)} of {len(man['kernels'])} kernels use tuned schedules; ok")
EOF
cmake -S out -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build >/dev/null
for t in 24 41; do
  inputs=()
  for f in "tiny-t$t"/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done
  build/tiny_run "${inputs[@]}" --output-dir "got-t$t" --repeat 1
  echo "tiny compiled with tuned schedules, text_len=$t:"
  "$py" "$here/compare_npy.py" "tiny-t$t/reference" "got-t$t" --tol 1e-4 --every-output --only trajectory
done

# Bad databases: each must fail with one line naming the file and the problem.
fails() {  # fails EXPECTED_TEXT ETAC_ARGS...
  local want=$1
  shift
  local err
  err=$($expect_error --no-output bad-out -- "$etac" "$@")
  case "$err" in
    *"expect_error:"*) echo "FAIL: $err"; exit 1 ;;
    *"$want"*) echo "ok: $err" ;;
    *) echo "FAIL: expected '$want' in: $err"; exit 1 ;;
  esac
  if [ -e bad-out ]; then echo "FAIL: bad-out written"; exit 1; fi
}
echo '{"format": 1, "target": ' >not-json.json
fails "not-json.json: not valid JSON" compile tiny-t24/model.onnx -o bad-out --schedules not-json.json
fails "missing.json: cannot read the schedule database" compile tiny-t24/model.onnx -o bad-out --schedules missing.json
"$py" -c "
import json; db = json.load(open('schedules.json')); db['format'] = 7; json.dump(db, open('format.json', 'w'))
db['format'] = 1; db['target'] = 'arm-64-linux'; json.dump(db, open('target.json', 'w'))
db = json.load(open('schedules.json')); db['kernels'][0]['knobs']['mr'] = 1000; json.dump(db, open('value.json', 'w'))
db = json.load(open('schedules.json')); db['kernels'][0]['knobs']['warp'] = 4; json.dump(db, open('unknown.json', 'w'))
db = json.load(open('schedules.json')); db['kernels'].append(db['kernels'][0]); json.dump(db, open('twice.json', 'w'))
db = json.load(open('schedules.json')); del db['kernels'][0]['knobs']; json.dump(db, open('noknobs.json', 'w'))
db = json.load(open('schedules.json')); db['kernels'][0]['knobs']['mr'] = -1; json.dump(db, open('negative.json', 'w'))
"
fails 'format.json: "format" must be 1' compile tiny-t24/model.onnx -o bad-out --schedules format.json
fails "target.json: tuned for target arm-64-linux" compile tiny-t24/model.onnx -o bad-out --schedules target.json
fails "value.json: kernel '" compile tiny-t24/model.onnx -o bad-out --schedules value.json
fails "unknown.json: kernel '" compile tiny-t24/model.onnx -o bad-out --schedules unknown.json
fails "is listed twice" compile tiny-t24/model.onnx -o bad-out --schedules twice.json
fails 'has no "knobs" object' compile tiny-t24/model.onnx -o bad-out --schedules noknobs.json
fails "negative.json: kernels[0] knob 'mr' must be an integer from 0 to 1048576" compile tiny-t24/model.onnx \
  -o bad-out --schedules negative.json
fails "cannot run on this machine" tune tiny-t24/model.onnx -o bad-out --target arm-64-linux
fails "is not an autoscheduler" compile tiny-t24/model.onnx -o bad-out --autoschedule adams2020
echo "tune_tiny: all ok"
