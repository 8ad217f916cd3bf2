/* ARM semihosting (the debugger's calls, served by QEMU with -semihosting): console output, host
 * files and the exit status. No C library stdio is needed. */
#ifndef SEMIHOST_H
#define SEMIHOST_H

static inline long semihost_call(long op, const void *arg)
{
    register long r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static inline unsigned semihost_strlen(const char *s)
{
    unsigned n = 0;
    while (s[n]) n++;
    return n;
}

/* SYS_WRITE0: a NUL-terminated string to the host's console. */
static inline void semihost_puts(const char *s)
{
    semihost_call(0x04, s);
}

/* SYS_OPEN in mode "wb" (5): a host file for writing; -1 on failure. */
static inline long semihost_open_wb(const char *path)
{
    const long args[3] = {(long)path, 5, (long)semihost_strlen(path)};
    return semihost_call(0x01, args);
}

/* SYS_WRITE: 0 when every byte was written. */
static inline long semihost_write(long fd, const void *buf, unsigned long len)
{
    const long args[3] = {fd, (long)buf, (long)len};
    return semihost_call(0x05, args);
}

static inline void semihost_close(long fd)
{
    const long args[1] = {fd};
    semihost_call(0x02, args);
}

/* SYS_EXIT: ADP_Stopped_ApplicationExit (QEMU exits 0) or ADP_Stopped_RunTimeErrorUnknown (1). */
static inline void semihost_exit(int status)
{
    semihost_call(0x18, (const void *)(status == 0 ? 0x20026L : 0x20023L));
    for (;;) {
    }
}

#endif
