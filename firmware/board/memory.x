/* STM32F407VG (STM32F4DISCOVERY): 1 MiB flash, 128 KiB SRAM1+SRAM2
   (the 64 KiB CCM RAM at 0x10000000 is not used). The code's budget is the
   first 128 KiB of flash (sectors 0-4) and 16 KiB of RAM; the motion
   library has its own region, sectors 5-11 (7 x 128 KiB from 0x08020000),
   so that it can be erased and written apart from the code.
   firmware/scripts/check-size.sh checks both on the release ELF. */
MEMORY
{
  FLASH   : ORIGIN = 0x08000000, LENGTH = 128K
  LIBRARY : ORIGIN = 0x08020000, LENGTH = 896K
  RAM     : ORIGIN = 0x20000000, LENGTH = 128K
}

/* The library image (crane-sim library-image, FORMAT.md "Library image")
   is written into the LIBRARY region on its own (probe-rs download
   --base-address 0x08020000, docs/firmware.md); the firmware links
   nothing there and reads it through these two symbols
   (crane_motion_library::region). */
__library_start = ORIGIN(LIBRARY);
__library_end = ORIGIN(LIBRARY) + LENGTH(LIBRARY);
