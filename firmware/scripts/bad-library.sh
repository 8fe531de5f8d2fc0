#!/usr/bin/env bash
# The motion library's checks before it reaches a board: building the
# library image (crane-sim library-image, which refuses what the board's
# boot check would refuse) from a library with a corrupted table (one byte
# flipped after signing), an unsigned table, a table signed with another
# key, a well-formed table that loosens the firmware's safety limits, an
# empty library, more tables than the selection pins address, no manifest,
# a table the manifest names but the folder lacks (a library cut short), a
# table changed after the manifest, a table the manifest does not name, or
# a signing key the build does not trust must fail, naming the file and the
# reason; and the firmware build must refuse a production key that is not a
# curve point. (The board's own refusals of a missing, tampered or
# foreign-signed image: firmware/app/tests/app.rs and qemu-tests.sh.)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
host="$(rustc -vV | sed -n 's/^host: //p')"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
(cd "$root" && cargo build -q --release -p crane-sim)
sim="$root/target/release/crane-sim"
passed=0
failed=0
check() { # NAME EXPECTED-TEXT COMMAND...
  local name="$1" expected="$2" log="$scratch/$1.log"
  shift 2
  if "$@" >"$log" 2>&1; then
    echo "FAIL $name: it succeeded"
    failed=$((failed + 1))
  elif grep -qF "$expected" "$log"; then
    echo "ok   $name: $(grep -F 'error:' "$log" | head -1)"
    passed=$((passed + 1))
  else
    echo "FAIL $name: it failed without \"$expected\":"
    cat "$log"
    failed=$((failed + 1))
  fi
}
image() { # NAME LIBRARY EXPECTED-TEXT [crane-sim options]
  local name="$1" dir="$2" expected="$3"
  shift 3
  check "$name" "$expected" "$sim" "$@" library-image --library "$dir" --out "$scratch/$name.img"
  if [ -e "$scratch/$name.img" ]; then
    echo "FAIL $name: an image was written"
    failed=$((failed + 1))
  fi
}

manifest() { "$sim" manifest "$1" >/dev/null; }
mkdir -p "$scratch/corrupt" "$scratch/empty" "$scratch/many" "$scratch/loose" \
  "$scratch/no-manifest" "$scratch/cut-short" "$scratch/changed" "$scratch/extra"
cp "$root/motions/library/circle.bin" "$scratch/corrupt/circle.bin"
# flip bits in the middle of the valve commands (the manifest written
# after it: the signature is what refuses it)
printf '\x55' | dd of="$scratch/corrupt/circle.bin" bs=1 seek=4000 conv=notrunc status=none
manifest "$scratch/corrupt"
image corrupted-table "$scratch/corrupt" "circle.bin: the table's signature does not verify"
# --release: the tests' stage built crane-core's dependencies in release
# (in the dev profile they were all compiled again, ~40 s on 2 cores)
sample() { (cd "$root" && cargo run -q --release -p crane-core --features alloc,f64 --example sample_table -- "$@"); }
mkdir -p "$scratch/unsigned" "$scratch/foreign"
sample "$scratch/unsigned/sample.bin"
manifest "$scratch/unsigned"
image unsigned-table "$scratch/unsigned" "sample.bin: the table is not signed"
# a key of this run only: not the development key, not built in
printf '%s\n' "$(head -c 32 /dev/urandom | od -An -tx1 | tr -d ' \n')" >"$scratch/other-key.txt"
sample --sign "$scratch/other-key.txt" "$scratch/foreign/sample.bin"
manifest "$scratch/foreign"
image foreign-key "$scratch/foreign" "sample.bin: the table is signed with key"
# the committed library, the directory signed with a key the build does not trust
image untrusted-signing-key "$root/motions/library" "is not one this build trusts" \
  --signing-key "$scratch/other-key.txt"
sample --loose --sign "$root/keys/development-signing-key.txt" "$scratch/loose/loose.bin"
manifest "$scratch/loose"
image loosened-limit "$scratch/loose" "loose.bin: cannot be played: table field max_deviation loosens the firmware's safety limits"
image empty-library "$scratch/empty" "manifest.tsv: cannot read"
for i in 1 2 3 4 5 6 7 8 9; do cp "$root/motions/library/parabola.bin" "$scratch/many/p$i.bin"; done
manifest "$scratch/many"
image too-many-tables "$scratch/many" "9 tables, but the selection pins address at most 8"
cp "$root/motions/library/parabola.bin" "$scratch/no-manifest/"
image no-manifest "$scratch/no-manifest" "manifest.tsv: cannot read"
# the committed library with one table gone, as a killed bake leaves it
cp "$root"/motions/library/* "$scratch/cut-short/"
rm "$scratch/cut-short/pile-to-bunk.bin"
image cut-short "$scratch/cut-short" "pile-to-bunk.bin: cannot read"
# a table from another bake under a manifest's name
cp "$root"/motions/library/* "$scratch/changed/"
cp "$root/motions/library/parabola.bin" "$scratch/changed/circle.bin"
image changed-table "$scratch/changed" "circle.bin does not match its manifest"
cp "$root"/motions/library/* "$scratch/extra/"
cp "$root/motions/library/parabola.bin" "$scratch/extra/zz-extra.bin"
image extra-table "$scratch/extra" "zz-extra.bin is not in its manifest"
image missing-folder "$scratch/nonexistent" "cannot read"
# the identity point's encoding: a curve point of small order. In the
# firmware's own target folder, where the application's host tests (the
# stage before) compiled its dependencies: only the build script runs again
# (a folder of its own compiled them all once more, ~60 s on 2 cores)
check production-key-not-a-point "CRANE_PRODUCTION_PUBLIC_KEY is not a public key" \
  env CRANE_PRODUCTION_PUBLIC_KEY="01$(printf '%062x' 0)" bash -c "cd '$root/firmware' && cargo build -q -p crane-firmware \
      --target '$host'"
echo "motion library checks: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
