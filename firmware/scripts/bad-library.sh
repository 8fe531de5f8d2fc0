#!/usr/bin/env bash
# The motion library's build-time check: building the firmware against a
# library with a corrupted table (one byte flipped after signing), an
# unsigned table, a table signed with another key, a development-signed
# library on a production build, a well-formed table that loosens the
# firmware's safety limits, an empty library, more tables than the
# selection pins address, no manifest, a table the manifest names but the
# folder lacks (a library cut short), a table changed after the manifest,
# or a table the manifest does not name must fail, naming the file and the
# reason.
# (The motion library crate's build script, library/build.rs, reads CRANE_MOTION_LIBRARY.)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
host="$(rustc -vV | sed -n 's/^host: //p')"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
passed=0
failed=0
expect_failure() { # NAME LIBRARY EXPECTED-TEXT
  local log="$scratch/$1.log"
  if (cd "$root/firmware" && CRANE_MOTION_LIBRARY="$2" cargo build -q -p crane-firmware \
      --target "$host" --target-dir "$root/target/firmware-bad-library") >"$log" 2>&1; then
    echo "FAIL $1: the build succeeded"
    failed=$((failed + 1))
  elif grep -qF "$3" "$log"; then
    echo "ok   $1: $(grep -F 'error: motion library' "$log" | head -1)"
    passed=$((passed + 1))
  else
    echo "FAIL $1: the build failed without \"$3\":"
    cat "$log"
    failed=$((failed + 1))
  fi
}

manifest() { (cd "$root" && cargo run -q --release -p crane-sim -- manifest "$1" >/dev/null); }
mkdir -p "$scratch/corrupt" "$scratch/empty" "$scratch/many" "$scratch/loose" \
  "$scratch/no-manifest" "$scratch/cut-short" "$scratch/changed" "$scratch/extra"
cp "$root/motions/library/circle.bin" "$scratch/corrupt/circle.bin"
# flip bits in the middle of the valve commands (the manifest written
# after it: the signature is what refuses it)
printf '\x55' | dd of="$scratch/corrupt/circle.bin" bs=1 seek=4000 conv=notrunc status=none
manifest "$scratch/corrupt"
expect_failure corrupted-table "$scratch/corrupt" "circle.bin: invalid table: the table's signature does not verify"
sample() { (cd "$root" && cargo run -q -p crane-core --features alloc,f64 --example sample_table -- "$@"); }
mkdir -p "$scratch/unsigned" "$scratch/foreign"
sample "$scratch/unsigned/sample.bin"
manifest "$scratch/unsigned"
expect_failure unsigned-table "$scratch/unsigned" "sample.bin: invalid table: the table is not signed"
# a key of this run only: not the development key, not built in
printf '%s\n' "$(head -c 32 /dev/urandom | od -An -tx1 | tr -d ' \n')" >"$scratch/other-key.txt"
sample --sign "$scratch/other-key.txt" "$scratch/foreign/sample.bin"
manifest "$scratch/foreign"
expect_failure foreign-key "$scratch/foreign" "sample.bin: invalid table: the table is signed with key"
# a production firmware (given its public key) refuses the committed,
# development-signed library
# (a stand-in production key: RFC 8032's test-1 public key)
production_public=d75a980182b10ab7d54bfed3c964073a0ee172f3daa62325af021a68f707511a
CRANE_PRODUCTION_PUBLIC_KEY="$production_public" expect_failure development-on-production "$root/motions/library" \
  "invalid table: the table is signed with the development key"
# the identity point's encoding: a curve point of small order
CRANE_PRODUCTION_PUBLIC_KEY="01$(printf '%062x' 0)" expect_failure production-key-not-a-point "$root/motions/library" \
  "CRANE_PRODUCTION_PUBLIC_KEY is not a public key"
sample --loose --sign "$root/keys/development-signing-key.txt" "$scratch/loose/loose.bin"
manifest "$scratch/loose"
expect_failure loosened-limit "$scratch/loose" "loose.bin: cannot be played: table field max_deviation loosens the firmware's safety limits"
expect_failure empty-library "$scratch/empty" "no *.bin motion tables"
for i in 1 2 3 4 5 6 7 8 9; do cp "$root/motions/library/parabola.bin" "$scratch/many/p$i.bin"; done
manifest "$scratch/many"
expect_failure too-many-tables "$scratch/many" "9 tables, but the selection pins address at most 8"
cp "$root/motions/library/parabola.bin" "$scratch/no-manifest/"
expect_failure no-manifest "$scratch/no-manifest" "cannot read the library's manifest"
# the committed library with one table gone, as a killed bake leaves it
cp "$root"/motions/library/* "$scratch/cut-short/"
rm "$scratch/cut-short/pile-to-bunk.bin"
expect_failure cut-short "$scratch/cut-short" "pile-to-bunk.bin: named by the manifest but cannot be read"
# a table from another bake under a manifest's name
cp "$root"/motions/library/* "$scratch/changed/"
cp "$root/motions/library/parabola.bin" "$scratch/changed/circle.bin"
expect_failure changed-table "$scratch/changed" "circle.bin: does not match the library's manifest"
cp "$root"/motions/library/* "$scratch/extra/"
cp "$root/motions/library/parabola.bin" "$scratch/extra/zz-extra.bin"
expect_failure extra-table "$scratch/extra" "zz-extra.bin is not in the library's manifest"
expect_failure missing-folder "$scratch/nonexistent" "cannot read the folder"
echo "motion library build check: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
