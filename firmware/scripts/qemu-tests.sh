#!/usr/bin/env bash
# QEMU tests of the firmware (run by .ci/run):
#  1. record the golden vectors on the host (crane-sim golden record: the
#     library's plays and the commissioning vectors);
#  2. build the library image (crane-sim library-image) and the QEMU
#     firmware (release), and run each vector on qemu-system-arm -machine
#     mps2-an386 -cpu cortex-m4, -icount shift=0, the image loaded into the
#     library region as probe-rs writes it on the board;
#  3. require the firmware's outputs to equal the host's bit for bit;
#  4. decode the defmt log (defmt-print) and require the expected lines:
#     the motion selected with the table's fingerprint, started, and finished
#     or aborted with the expected reason, and the boot check's refusal of
#     the library's first table with a byte flipped after signing
#     (BadSignature);
#  5. report the per-tick instruction count and the stack high-water mark;
#  6. boot with no image, and with an image whose table changed after it
#     was signed: the boot must report why and play nothing with every
#     selection, enable and start held.
# Usage: firmware/scripts/qemu-tests.sh [OUT_DIR]   (default target/qemu-golden)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
out="${1:-$root/target/qemu-golden}"
elf="$root/firmware/target/thumbv7em-none-eabihf/release/crane-firmware-qemu"
sim="$root/target/release/crane-sim"

(cd "$root" && cargo build --release -q -p crane-sim)
# the QEMU runs' image holds the library and the reference tables (the
# paper's Bezier estimator, not flashed on a crane, so that its estimator
# kind is played on the Cortex-M4 too); a crane's image holds the library
vectors_library="$out/library"
rm -rf "$vectors_library" && mkdir -p "$vectors_library"
cp "$root"/motions/library/*.bin "$root"/motions/reference/*.bin "$vectors_library/"
# a library put together here: its own manifest, in file-name order
"$sim" manifest "$vectors_library" >/dev/null
"$sim" golden record --out "$out" --library "$vectors_library" >/dev/null
image="$out/library.img"
"$sim" library-image --library "$vectors_library" --out "$image" >/dev/null
(cd "$root/firmware" && cargo build --release -q -p crane-firmware-qemu)
# the library region of qemu/memory.x
image_addr=0x00100000
qemu() {
  timeout 300 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
    -monitor none -serial none -icount shift=0 "$@" -kernel "$elf"
}

# run_raw NAME FILE [ARG ...]: the QEMU binary with the library region
# loaded from FILE (nothing loaded if FILE is empty) and the semihosting
# arguments ARG; its defmt output in NAME.defmt; returns QEMU's exit code
run_raw() {
  local name="$1" file="$2" args="arg=crane-firmware-qemu" a rc=0
  shift 2
  local loader=()
  [ -n "$file" ] && loader=(-device "loader,file=$file,addr=$image_addr")
  for a in "$@"; do args="$args,arg=$a"; done
  qemu "${loader[@]}" -semihosting-config "enable=on,target=native,$args" >"$out/$name.defmt" || rc=$?
  return "$rc"
}

# decode NAME: NAME.defmt decoded into NAME.log
decode() {
  defmt-print -e "$elf" <"$out/$1.defmt" >"$out/$1.log" 2>&1 || true
}

# run_case NAME FILE [ARG ...]: run_raw, then its output decoded
run_case() {
  local rc=0
  run_raw "$@" || rc=$?
  decode "$1"
  return "$rc"
}

passed=0
failed=0
fail() {
  echo "FAIL $1: $2"
  failed=$((failed + 1))
}
while IFS=$'\t' read -r name motion final event fingerprint ran; do
  rc=0
  run_case "$name" "$image" "$out/$name.in" "$out/$name.actual" || rc=$?
  if [ "$rc" -ne 0 ]; then
    fail "$name" "qemu exited with $rc; log:"
    cat "$out/$name.log"
    continue
  fi
  if ! "$sim" golden compare "$out/$name.expected" "$out/$name.actual"; then
    fail "$name" "outputs differ from the host's"
    continue
  fi
  ok=1
  expected=("motion $motion $event" "with byte 1000 flipped after signing refused, valves neutral and unpowered" "motion 0 refused, valves stay neutral: Signature(BadSignature)")
  # a refused start never runs: no "started" line (the host says which)
  [[ "$ran" == ran ]] && expected=("motion $motion started" "${expected[@]}")
  for line in "${expected[@]}"; do
    if ! grep -qF "$line" "$out/$name.log"; then
      fail "$name" "log lacks \"$line\"; log:"
      cat "$out/$name.log"
      ok=0
      break
    fi
  done
  [ "$ok" -eq 1 ] || continue
  # the selection line shows the table's provenance: "fingerprint [9a, 17, …]"
  logged="$(sed -n 's/.*selected: .*fingerprint \[\(.*\)\].*/\1/p' "$out/$name.log" | head -1 | tr -d ', ')"
  if [ "$logged" != "$fingerprint" ]; then
    fail "$name" "log shows fingerprint \"$logged\", the table has \"$fingerprint\""
    continue
  fi
  echo "ok   $name: $final ($event), table fingerprint $fingerprint"
  grep -oE '(image cost|boot cost|signature cost|step cost|tick cost|stack): .*' "$out/$name.log" | sed 's/^/     /'
  passed=$((passed + 1))
done <"$out/cases.tsv"
# commissioning mode: each motion's signed commissioning plan in the
# library region, the commissioning key held (the `commissioning` argument),
# a tracking session on the simulator's inputs (every session of the
# parabola's and the circle's bakes: each load point, each repeat); the
# outputs (row, phase, valve commands) must be the host's bit for bit
# the board's recordings start empty: every session in them is one QEMU
# recorded in this run
rm -rf "$out"/*-commissioning-board
while IFS=$'\t' read -r name motion rows load_point repeat tip_mass; do
  rc=0
  plan="$out/$motion-commissioning.plan"
  run_case "$name" "$plan" commissioning "$out/$name.in" "$out/$name.actual" || rc=$?
  if [ "$rc" -ne 0 ]; then
    fail "$name" "qemu exited with $rc; log:"
    cat "$out/$name.log"
    continue
  fi
  if ! cmp -s "$out/$name.expected" "$out/$name.actual"; then
    # the first differing record (13 bytes each: row, phase, commands)
    at="$(cmp "$out/$name.expected" "$out/$name.actual" 2>&1 | sed -n 's/.* byte \([0-9]*\).*/\1/p')"
    fail "$name" "outputs differ from the host's from tick $(( (${at:-1} - 1) / 13 ))"
    continue
  fi
  if ! grep -qF "row $rows: Finished" "$out/$name.log"; then
    fail "$name" "log lacks \"row $rows: Finished\"; log:"
    cat "$out/$name.log"
    continue
  fi
  # the stream: the board's defmt records decoded on the host into a
  # tracking session recording, its commands the host's, read back as a
  # build reads it, and byte for byte the simulator's recording of the
  # same session (the transducers' counts, the key-on zero streamed with
  # the session)
  mass_arg=()
  [ "$tip_mass" = "-" ] || mass_arg=(--tip-mass-kg "$tip_mass")
  if ! imported="$("$sim" recording import "$out/$name.defmt" --elf "$elf" --plan "$plan" \
    --out "$out/$motion-commissioning-board" --load-point "$load_point" --repeat "$repeat" "${mass_arg[@]}" \
    --expect "$out/$name.expected" 2>&1)"; then
    fail "$name" "recording import: $imported"
    continue
  fi
  session="$(printf 'tracking-%02d-%d.mcap' "$load_point" "$repeat")"
  if ! cmp -s "$out/$motion-commissioning-board/$session" "$out/$motion-commissioning-sim/$session"; then
    fail "$name" "the imported $session differs from the simulator's recording of the same session"
    continue
  fi
  echo "ok   $name: $rows rows of $motion tracked (load point $load_point, session $repeat), commands bit-identical to the host's, finished; streamed, imported, the recording byte-identical to the simulator's"
  if [ "$load_point$repeat" = "00" ]; then
    grep -oE '(commissioning tick cost|stack): .*' "$out/$name.log" | sed 's/^/     /'
    echo "$imported" | head -1 | sed 's/^[^:]*: /     stream: /'
  fi
  passed=$((passed + 1))
done <"$out/commissioning.tsv"
# commissioning plays, stage by stage as a crane's commissioning runs
# them: `crane-sim commissioning-stage` reads the board's recordings so far
# (first the 36 tracking sessions imported above) and names the next stage,
# the table the build plays next in a region after the signed plan and the
# plays it asks; that must be the batch `golden record` wrote from the
# simulator's bake (the same region and requests, byte for byte). QEMU runs
# every play of it (`commissioning-plays`: one power-up of the play mode per
# play, the simulator's inputs), its outputs must be the host's bit for
# bit, and its stream, imported (`crane-sim recording import-plays`) into
# the board's recordings, byte for byte the simulator's recording of each
# play; until the stage command finds every session recorded
for motion in parabola circle; do
  board="$out/$motion-commissioning-board"
  batches="$(grep -c "^$motion-plays-" "$out/plays.tsv")"
  k=0
  while :; do
    stage="$out/$motion-stage-$k"
    rm -rf "$stage"
    if ! said="$("$sim" commissioning-stage "$root/motions/specs/$motion.toml" --recordings "$board" --out "$stage" 2>&1)"; then
      fail "$motion-stage-$k" "crane-sim commissioning-stage: $said"
      break
    fi
    if [[ "$said" == *"every session is recorded"* ]]; then
      break
    fi
    name="$motion-plays-$k"
    IFS=$'\t' read -r _ _ plays sha kind < <(grep "^$name"$'\t' "$out/plays.tsv")
    region="$stage/$motion-$sha.region"
    requests="$stage/$motion-$sha.requests.json"
    if [ "$k" -ge "$batches" ] || ! cmp -s "$region" "$out/$name.region" || ! cmp -s "$requests" "$out/$name.requests.json"; then
      fail "$name" "the stage the build asks is not the bake's batch $k: $said"
      break
    fi
    rc=0
    # the import decodes the stream (defmt-print would take 9 s for the
    # circle's calibration plays): the log is decoded only when QEMU failed
    run_raw "$name" "$region" commissioning-plays "$out/$name.in" "$out/$name.actual" || rc=$?
    if [ "$rc" -ne 0 ]; then
      decode "$name"
      fail "$name" "qemu exited with $rc; log:"
      grep -v 'commissioning play ' "$out/$name.log"
      break
    fi
    if ! "$sim" golden compare "$out/$name.expected" "$out/$name.actual"; then
      fail "$name" "outputs differ from the host's"
      break
    fi
    if ! imported="$("$sim" recording import-plays "$out/$name.defmt" --elf "$elf" --region "$region" \
      --requests "$requests" --out "$board" 2>&1)"; then
      fail "$name" "recording import-plays: $imported"
      break
    fi
    differ=0
    same=0
    for f in "$board/$kind-$sha"-*.mcap; do
      if cmp -s "$f" "$out/$motion-commissioning-sim/$(basename "$f")"; then
        same=$((same + 1))
      else
        differ=$((differ + 1))
      fi
    done
    if [ "$differ" -ne 0 ] || [ "$same" -ne "$plays" ]; then
      fail "$name" "$same of $plays imported plays byte-identical to the simulator's recordings, $differ differ"
      break
    fi
    echo "ok   $name: the stage the build asked ($plays $kind plays of $motion's table $sha, the bake's batch $k); outputs bit-identical to the host's; streamed, imported, every recording byte-identical to the simulator's"
    # the board's own lines, as the import prints them
    echo "$imported" | grep -oE '(play tick cost|stack): .*' | sed 's/^/     /'
    echo "$imported" | head -1 | sed 's/^[^:]*: /     stream: /'
    passed=$((passed + 1))
    k=$((k + 1))
  done
  if [ "$k" -ne "$batches" ]; then
    fail "$motion-stages" "$k stages played, the bake played $batches"
  fi
done
# a play stream the import refuses: cut in the middle of a play, or the
# plays of another motion's table
head -c "$(($(stat -c %s "$out/parabola-plays-0.defmt") / 2))" "$out/parabola-plays-0.defmt" >"$out/short-plays.defmt"
for bad in "short-plays.defmt:parabola-plays-0:plays (key-on zero lines), 60 asked" \
  "parabola-plays-0.defmt:circle-plays-0:off the planned start"; do
  IFS=: read -r stream case expected <<<"$bad"
  if said="$("$sim" recording import-plays "$out/$stream" --elf "$elf" --region "$out/$case.region" \
    --requests "$out/$case.requests.json" --out "$out/refused-plays" 2>&1)"; then
    fail "import-plays-$stream" "accepted a stream cut short or of another table"
  elif [[ "$said" != error:*"$expected"* ]] || [ "$(echo "$said" | wc -l)" -ne 1 ]; then
    fail "import-plays-$stream" "expected one error line with \"$expected\", got: $said"
  elif [ -n "$(find "$out/refused-plays" -name '*.mcap' 2>/dev/null)" ]; then
    fail "import-plays-$stream" "a refused import left recordings behind"
  else
    echo "ok   import-plays refuses $stream with $case.region: $said"
    passed=$((passed + 1))
  fi
done
# each table built from the board's sessions alone (the tracking sessions
# and every stage's plays QEMU recorded and the host imported; as many as
# the simulator's bake recorded), with `crane-sim build` (no simulation):
# the committed table byte for byte
for motion in parabola circle; do
  name="$motion-build"
  board="$out/$motion-commissioning-board"
  recorded="$(find "$out/$motion-commissioning-sim" -name '*.mcap' | wc -l)"
  tracked="$(find "$board" -name 'tracking-*.mcap' 2>/dev/null | wc -l)"
  boards="$(find "$board" -name '*.mcap' 2>/dev/null | wc -l)"
  if [ "$recorded" -eq 0 ] || [ "$boards" -ne "$recorded" ]; then
    fail "$name" "$boards sessions recorded on QEMU, the bake has $recorded"
  elif ! said="$("$sim" build "$root/motions/specs/$motion.toml" --recordings "$board" \
    --out "$out/$motion-built.bin" 2>&1)"; then
    fail "$name" "crane-sim build: $said"
  elif ! cmp -s "$out/$motion-built.bin" "$root/motions/library/$motion.bin"; then
    fail "$name" "the table built from QEMU's sessions differs from motions/library/$motion.bin"
  else
    echo "ok   $name: built from QEMU's sessions alone ($tracked tracking sessions, $((boards - tracked)) plays): motions/library/$motion.bin byte for byte"
    passed=$((passed + 1))
  fi
done
# a stream the import refuses: cut short, or of another plan
first_case="$(head -1 "$out/commissioning.tsv" | cut -f1)"
other_motion="$(tail -1 "$out/commissioning.tsv" | cut -f2)"
# cut in the middle of the session
head -c "$(($(stat -c %s "$out/$first_case.defmt") * 3 / 4))" "$out/$first_case.defmt" >"$out/short.defmt"
first_motion="$(head -1 "$out/commissioning.tsv" | cut -f2)"
for bad in "short.defmt:$first_motion:cut short after" "$first_case.defmt:$other_motion:rows tracked, the plan has"; do
  IFS=: read -r stream motion expected <<<"$bad"
  if said="$("$sim" recording import "$out/$stream" --elf "$elf" --plan "$out/$motion-commissioning.plan" --out "$out/refused-recording" 2>&1)"; then
    fail "import-$stream" "accepted a stream of another plan or cut short"
  elif [[ "$said" != error:*"$expected"* ]] || [ "$(echo "$said" | wc -l)" -ne 1 ]; then
    fail "import-$stream" "expected one error line with \"$expected\", got: $said"
  else
    echo "ok   import refuses $stream with $motion-commissioning.plan: $said"
    passed=$((passed + 1))
  fi
done
# a commissioning plan in the region without the commissioning key: the
# board boots as in production, finds no library image and plays nothing
# (the no-image case below with the plan as the region's content)
plan_without_key="$(head -1 "$out/commissioning.tsv" | cut -f2)-commissioning"
# a board with no image, and one whose first table changed after the image
# was signed (the directory's SHA-256 no longer matches)
# entry 0's offset: bytes 16-19, little-endian (FORMAT.md "Library image";
# od reads the host's order, little-endian on the x86-64 and arm64 hosts CI runs on)
first="$(od -An -tu4 -j16 -N4 "$image" | tr -d ' ')"
at=$((first + 1000))
byte="$(od -An -tu1 -j"$at" -N1 "$image" | tr -d ' ')"
cp "$image" "$out/tampered.img"
# shellcheck disable=SC2059 # the octal escape is the format
printf "$(printf '\\%03o' $((byte ^ 16)))" | dd of="$out/tampered.img" bs=1 seek="$at" conv=notrunc status=none
for run in "no-image::Missing" "tampered-image:$out/tampered.img:TableDigest { pin: 0 }" \
  "plan-without-key:$out/$plan_without_key.plan:Missing"; do
  IFS=: read -r name file reason <<<"$run"
  rc=0
  run_case "$name" "$file" || rc=$?
  ok=1
  [ "$rc" -eq 0 ] || { fail "$name" "qemu exited with $rc"; ok=0; }
  for line in "motion library refused, nothing can be played: $reason" "valves neutral and unpowered"; do
    if [ "$ok" -eq 1 ] && ! grep -qF "$line" "$out/$name.log"; then
      fail "$name" "log lacks \"$line\"; log:"
      cat "$out/$name.log"
      ok=0
    fi
  done
  [ "$ok" -eq 1 ] && { echo "ok   $name: refused ($reason), nothing played"; passed=$((passed + 1)); }
done
# the largest stack high-water mark of the runs, for check-size.sh
cat "$out"/*.log | sed -n 's/.*stack: \([0-9]*\) bytes used.*/\1/p' | sort -n | tail -1 >"$out/stack-bytes"
echo "qemu golden vectors: $passed passed, $failed failed"
[ "$failed" -eq 0 ] && [ "$passed" -gt 0 ]
