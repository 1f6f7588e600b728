/*
 * The few declarations of QEMU's TCG plugin API that icount.c uses, written here
 * because Debian ships neither the plugin header nor any plugin.
 *
 * They mirror plugin API version 1 (QEMU_PLUGIN_VERSION 1, QEMU 4.2 to 8.1; the
 * qemu-arm 7.2 of Debian bookworm loads a plugin declaring 1 and rejects 2). Only
 * what icount.c calls is declared; the functions are resolved at load time from
 * the qemu-arm executable itself (`nm -D /usr/bin/qemu-arm | grep qemu_plugin`).
 */
#ifndef COSEARCH_QEMU_PLUGIN_API_H
#define COSEARCH_QEMU_PLUGIN_API_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define QEMU_PLUGIN_EXPORT __attribute__((visibility("default")))

/* The API version this file mirrors; the plugin exports it as qemu_plugin_version. */
#define COSEARCH_QEMU_PLUGIN_API_VERSION 1

typedef uint64_t qemu_plugin_id_t;

/* What QEMU tells qemu_plugin_install about itself. */
typedef struct {
    const char *target_name;
    struct {
        int min;
        int cur;
    } version;
    bool system_emulation;
    union {
        struct {
            int smp_vcpus;
            int max_vcpus;
        } system;
    };
} qemu_info_t;

/* Opaque: a translation block being translated. */
struct qemu_plugin_tb;

typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*qemu_plugin_vcpu_syscall_cb_t)(qemu_plugin_id_t id, unsigned int vcpu_index,
                                              int64_t num, uint64_t a1, uint64_t a2, uint64_t a3,
                                              uint64_t a4, uint64_t a5, uint64_t a6, uint64_t a7,
                                              uint64_t a8);

/* The one inline operation of API version 1. */
enum qemu_plugin_op {
    QEMU_PLUGIN_INLINE_ADD_U64,
};

void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
void qemu_plugin_register_vcpu_tb_exec_inline(struct qemu_plugin_tb *tb, enum qemu_plugin_op op,
                                              void *ptr, uint64_t imm);
void qemu_plugin_register_vcpu_syscall_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_syscall_cb_t cb);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb, void *userdata);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
uint64_t qemu_plugin_tb_vaddr(const struct qemu_plugin_tb *tb);
/* Writes to QEMU's log: shown only with `-d plugin` (to stderr, or `-D file`). */
void qemu_plugin_outs(const char *string);

#endif
