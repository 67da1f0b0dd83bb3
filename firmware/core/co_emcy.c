/*
 * co_emcy.c - EMCY producer, 0x1001 and 0x1003 (see co_emcy.h).
 */
#include "co_node.h"

static void send_emcy(co_node_t *n, uint16_t code, uint8_t fault)
{
    if ((n->nmt.state != CO_NMT_STOPPED) && ((n->od.emcy_cob_id & 0x80000000u) == 0u)) {
        uint8_t d[8] = {0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u};
        co_le_put(d, code, 2u);
        d[2] = n->od.error_register;
        d[3] = fault;
        if (co_node_send(n, n->od.emcy_cob_id & 0x7FFu, d, 8u) == 0) {
            n->emcy_sent++;
        }
    }
}

void co_emcy_report(co_node_t *n, uint16_t code, uint8_t reg_bits, uint8_t fault)
{
    uint8_t i;
    n->od.error_register = (uint8_t)(n->od.error_register | 0x01u | reg_bits);
    for (i = (uint8_t)(EHSS_OD_ERROR_HISTORY - 1u); i > 0u; i--) {
        n->od.error_field[i] = n->od.error_field[i - 1u];
    }
    n->od.error_field[0] = code;
    if (n->od.error_count < EHSS_OD_ERROR_HISTORY) {
        n->od.error_count++;
    }
    send_emcy(n, code, fault);
}

void co_emcy_clear(co_node_t *n)
{
    n->od.error_register = 0u;
    send_emcy(n, 0u, 0u);
}

void co_emcy_clear_history(co_node_t *n)
{
    uint8_t i;
    for (i = 0u; i < EHSS_OD_ERROR_HISTORY; i++) {
        n->od.error_field[i] = 0u;
    }
    n->od.error_count = 0u;
}
