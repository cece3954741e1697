/* Test shim (LD_PRELOAD): writes to regular files under $FLIGHTLAB_FAULT_DIR fail with errno
 * $FLIGHTLAB_FAULT_ERRNO, as a full, read-only or failing file system would refuse them.
 * Built by tests/test_os_faults.py; never part of flightlab. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/uio.h>
#include <unistd.h>

static int refused(int fd) {
    const char *dir = getenv("FLIGHTLAB_FAULT_DIR");
    const char *number = getenv("FLIGHTLAB_FAULT_ERRNO");
    struct stat st;
    char link[64], path[PATH_MAX];
    ssize_t n;
    if (!dir || !number || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode))
        return 0;
    snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    n = readlink(link, path, sizeof path - 1);
    if (n < 0)
        return 0;
    path[n] = '\0';
    if (strncmp(path, dir, strlen(dir)) != 0)
        return 0;
    errno = atoi(number);
    return 1;
}

#define NEXT(name) static __typeof__(name) *next; if (!next) next = (__typeof__(name) *) dlsym(RTLD_NEXT, #name)

ssize_t write(int fd, const void *buf, size_t count) {
    NEXT(write);
    return count && refused(fd) ? -1 : next(fd, buf, count);
}

ssize_t pwrite(int fd, const void *buf, size_t count, off_t offset) {
    NEXT(pwrite);
    return count && refused(fd) ? -1 : next(fd, buf, count, offset);
}

ssize_t pwrite64(int fd, const void *buf, size_t count, off_t offset) {
    NEXT(pwrite64);
    return count && refused(fd) ? -1 : next(fd, buf, count, offset);
}

ssize_t writev(int fd, const struct iovec *iov, int iovcnt) {
    NEXT(writev);
    return iovcnt && refused(fd) ? -1 : next(fd, iov, iovcnt);
}

ssize_t pwritev(int fd, const struct iovec *iov, int iovcnt, off_t offset) {
    NEXT(pwritev);
    return iovcnt && refused(fd) ? -1 : next(fd, iov, iovcnt, offset);
}
