/* QEMU mps2-an500 (Cortex-M7): code in ZBT SSRAM1 at 0, data in ZBT SSRAM2/3 at 0x20000000.
   Sized like a mid-range Cortex-M7 part (1 MB flash, 256 KB RAM) so the numbers mean something. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1M
  RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}
