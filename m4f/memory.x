/* QEMU mps2-an386 (Cortex-M4F): the layout QEMU maps for this machine. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
