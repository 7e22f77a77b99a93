/* Test-only stand-in for Windows' bcryptprimitives.dll, which wine 8.0 (Debian bookworm) lacks:
 * Rust's std (1.78 and later) imports ProcessPrng from it for its random hash keys. Built
 * with mingw into bcryptprimitives.dll next to the test's .exe; the FMUs themselves never
 * ship it (every Windows since 8 has the real one).
 *
 *   x86_64-w64-mingw32-gcc -shared -O2 -o bcryptprimitives.dll bcryptprimitives.c -ladvapi32
 */
#define WIN32_LEAN_AND_MEAN
#include <windows.h>

/* advapi32's RtlGenRandom, exported as SystemFunction036. */
BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

/* BOOL ProcessPrng(PBYTE pbData, SIZE_T cbData): always TRUE on Windows. */
__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T size) {
    while (size > 0) {
        ULONG chunk = size > 0x10000000 ? 0x10000000 : (ULONG)size;
        if (!SystemFunction036(data, chunk)) return FALSE;
        data += chunk;
        size -= chunk;
    }
    return TRUE;
}
