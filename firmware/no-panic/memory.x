/* QEMU mps2-an386 (Cortex-M4): code in the 4 MiB SSRAM1 at 0x0 that QEMU
   loads the ELF into, data in the 4 MiB SSRAM2/3 at 0x20000000. The library
   image is given as opaque bytes (src/main.rs), not read from a region. */
MEMORY
{
  FLASH   : ORIGIN = 0x00000000, LENGTH = 1M
  LIBRARY : ORIGIN = 0x00100000, LENGTH = 3M
  RAM     : ORIGIN = 0x20000000, LENGTH = 4M
}
