/* The Van der Pol board as seen through the DAC and ADC: x1' = x2,
 * x2' = -x1 + eps (1 - b x1^2) x2 + u, with eps, b from the netlist (circuit/netlist.py
 * vdp_parameters(), passed on the command line), classical RK4 with u held. */
#ifndef BOARD_MODEL_H
#define BOARD_MODEL_H

typedef struct { double eps, b, x1, x2; } board_model;

void board_advance(board_model *m, double u_v, double dt_s);

#endif
