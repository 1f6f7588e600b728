/*
 * icount.so: a QEMU TCG plugin that counts the guest instructions a user-mode
 * process executes, for qemu-arm, which has no -icount.
 *
 *   qemu-arm -plugin ./icount.so -d plugin [-D log] ./prog
 *
 * prints `icount instructions N` at exit. Each translation block gets an inline
 * add of its instruction count, executed whenever the block is entered, so the
 * count costs one add per block and no callback; an instruction whose condition
 * fails still counts (as under -icount in system mode). A block left early by a
 * fault would over-count its tail, which a process that neither faults nor takes
 * signals never does. One counter for all vCPUs: exact for a single-threaded
 * guest only (a threaded one races on it).
 *
 * With the argument `marks=FD` it also records the count at every write(2) to file
 * descriptor FD and prints, per write, `icount mark K N` (N: instructions since
 * the process started). The syscall instruction ends its block, so the count at
 * the write is exact.
 */
#include "qemu-plugin-api.h"

#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

QEMU_PLUGIN_EXPORT int qemu_plugin_version = COSEARCH_QEMU_PLUGIN_API_VERSION;

/* ARM EABI syscall number of write(2). */
#define ARM_NR_WRITE 4

static uint64_t instructions;
static long marks_fd = -1;
static uint64_t *marks;
static size_t n_marks, cap_marks;

static void on_tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    qemu_plugin_register_vcpu_tb_exec_inline(tb, QEMU_PLUGIN_INLINE_ADD_U64, &instructions,
                                             qemu_plugin_tb_n_insns(tb));
}

static void on_syscall(qemu_plugin_id_t id, unsigned int vcpu, int64_t num, uint64_t a1,
                       uint64_t a2, uint64_t a3, uint64_t a4, uint64_t a5, uint64_t a6,
                       uint64_t a7, uint64_t a8)
{
    (void)id, (void)vcpu, (void)a2, (void)a3, (void)a4, (void)a5, (void)a6, (void)a7, (void)a8;
    if (num != ARM_NR_WRITE || (int64_t)a1 != marks_fd) {
        return;
    }
    if (n_marks == cap_marks) {
        size_t cap = cap_marks ? 2 * cap_marks : 1024;
        uint64_t *grown = realloc(marks, cap * sizeof *marks);
        if (!grown) {
            return;
        }
        marks = grown;
        cap_marks = cap;
    }
    marks[n_marks++] = instructions;
}

static void on_atexit(qemu_plugin_id_t id, void *userdata)
{
    (void)id, (void)userdata;
    char line[96];
    for (size_t i = 0; i < n_marks; i++) {
        snprintf(line, sizeof line, "icount mark %zu %" PRIu64 "\n", i, marks[i]);
        qemu_plugin_outs(line);
    }
    snprintf(line, sizeof line, "icount instructions %" PRIu64 "\n", instructions);
    qemu_plugin_outs(line);
    free(marks);
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc,
                                           char **argv)
{
    if (info->version.cur < COSEARCH_QEMU_PLUGIN_API_VERSION) {
        fprintf(stderr, "icount: QEMU plugin API %d, this plugin needs %d\n", info->version.cur,
                COSEARCH_QEMU_PLUGIN_API_VERSION);
        return -1;
    }
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "marks=", 6) == 0) {
            char *end;
            marks_fd = strtol(argv[i] + 6, &end, 10);
            if (*end != '\0' || marks_fd < 0) {
                fprintf(stderr, "icount: bad argument %s (marks=FD)\n", argv[i]);
                return -1;
            }
        } else {
            fprintf(stderr, "icount: unknown argument %s\n", argv[i]);
            return -1;
        }
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_trans);
    if (marks_fd >= 0) {
        qemu_plugin_register_vcpu_syscall_cb(id, on_syscall);
    }
    qemu_plugin_register_atexit_cb(id, on_atexit, NULL);
    return 0;
}
