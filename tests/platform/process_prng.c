/* Test-only stand-in for bcryptprimitives.dll under wine 8, which lacks its ProcessPrng export. Rust's standard
 * library on Windows imports ProcessPrng (Windows 10 and later have it), so without this the FMU's DLL does not
 * load under wine at all. It is copied beside the probe executable only, never into an archive; it fills the
 * buffer from RtlGenRandom (advapi32's SystemFunction036), which wine has. */
#include <windows.h>

BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T length) {
    while (length > 0) {
        ULONG chunk = length > 0x10000000 ? 0x10000000 : (ULONG)length;
        if (!SystemFunction036(data, chunk)) return FALSE;
        data += chunk;
        length -= chunk;
    }
    return TRUE;
}
