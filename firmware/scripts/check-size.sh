#!/usr/bin/env bash
# Flash and RAM of the release board firmware (llvm-size from rustup's
# llvm-tools) against the budget: the code (everything the ELF puts in
# flash) at most 128 KiB, the library image (crane-sim library-image of
# motions/library, flashed on its own into sectors 5-11 of the STM32F407VG)
# at most its 896 KiB region, nothing of the ELF in that region, and
# at most 24 KiB of RAM (of the part's 128 KiB SRAM: the boot check's
# Ed25519 verification, crane_core::signature, alone takes about 15 KB of
# stack, 3.8 KB more than the deepest tick; 24 KiB keeps 104 KiB free for
# what the commissioning recorder will need). RAM = statics (.data, .bss, .uninit) + the stack
# high-water mark measured by the QEMU run of the same application
# (firmware/scripts/qemu-tests.sh, cortex-m-rt paint-stack), passed as $1 in
# bytes.
# Usage: firmware/scripts/check-size.sh STACK_BYTES
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
stack="${1:?usage: check-size.sh STACK_BYTES}"
elf="$root/firmware/target/thumbv7em-none-eabihf/release/crane-firmware-board"
size="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin/llvm-size"
[ -x "$size" ] || { echo "error: $size missing (rustup component add llvm-tools)"; exit 1; }
section() { "$size" -A -d "$elf" | awk -v s="$1" '$1 == s { print $2 }' | sed 's/^$/0/'; }
vt=$(section .vector_table); text=$(section .text); ro=$(section .rodata)
data=$(section .data); bss=$(section .bss); uninit=$(section .uninit)
code=$((vt + text + ro + data))
# the highest flash address of the ELF's sections: below the library
# region at 0x08020000 (134348800)
elf_end="$("$size" -A -d "$elf" | awk '$3 >= 134217728 && $3 < 536870912 && $3 + $2 > m { m = $3 + $2 } END { printf "%d", m }')"
image="$root/target/library.img"
(cd "$root" && cargo run -q --release -p crane-sim -- library-image --out "$image" >/dev/null)
library=$(stat -c %s "$image")
statics=$((data + bss + ${uninit:-0}))
ram=$((statics + stack))
tables=0
for t in "$root"/motions/library/*.bin; do tables=$((tables + $(stat -c %s "$t"))); done
echo "board firmware (STM32F407VG, release): code $code B ($((code * 100 / 131072))% of 128 KiB, up to $(printf '%#x' "$elf_end")), library image $library B ($((library * 100 / 917504))% of its 896 KiB region at 0x08020000; tables $tables B)"
echo "  .vector_table $vt  .text $text  .rodata $ro  .data $data"
echo "  RAM $ram B ($((ram * 100 / 24576))% of 24 KiB): statics $statics B (.data $data, .bss $bss, .uninit ${uninit:-0} = defmt-rtt buffer and the RTIC tick task's local resources) + stack $stack B (QEMU high-water mark)"
fail=0
[ "$code" -le 131072 ] || { echo "FAIL code budget: $code > 131072"; fail=1; }
[ "$elf_end" -le $((0x08020000)) ] || { echo "FAIL the firmware reaches into the library region: up to $elf_end"; fail=1; }
[ "$library" -ge "$tables" ] || { echo "FAIL the library image holds $library B, the tables $tables B: a table is not in it"; fail=1; }
[ "$library" -le 917504 ] || { echo "FAIL library region: $library > 917504"; fail=1; }
[ "$ram" -le 24576 ] || { echo "FAIL RAM budget: $ram > 24576"; fail=1; }
[ "$fail" -eq 0 ] && echo "size budget: 5 passed, 0 failed"
exit "$fail"
