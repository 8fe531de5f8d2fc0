/* STM32F407VG (STM32F4DISCOVERY): 1 MiB flash, 128 KiB SRAM1+SRAM2
   (the 64 KiB CCM RAM at 0x10000000 is not used). The firmware's budget is
   128 KiB of flash and 16 KiB of RAM: firmware/scripts/check-size.sh checks
   it on the release ELF. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
