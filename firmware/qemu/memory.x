/* QEMU mps2-an386 (Cortex-M4): code in the 4 MiB SSRAM1 at 0x0 that QEMU
   loads the ELF into, data in the 4 MiB SSRAM2/3 at 0x20000000. As on the
   board, the motion library image has a region of its own: SSRAM1's last
   3 MiB. */
MEMORY
{
  FLASH   : ORIGIN = 0x00000000, LENGTH = 1M
  LIBRARY : ORIGIN = 0x00100000, LENGTH = 3M
  RAM     : ORIGIN = 0x20000000, LENGTH = 4M
}

/* The library image is loaded into LIBRARY by QEMU's generic loader
   (-device loader,file=IMAGE,addr=0x00100000; firmware/scripts/qemu-tests.sh),
   as probe-rs writes it on the board; the firmware links nothing there. */
__library_start = ORIGIN(LIBRARY);
__library_end = ORIGIN(LIBRARY) + LENGTH(LIBRARY);
