#include "board_model.h"

static void f(const board_model *m, double x1, double x2, double u, double *d1, double *d2) {
    *d1 = x2;
    *d2 = -x1 + m->eps * (1.0 - m->b * x1 * x1) * x2 + u;
}

void board_advance(board_model *m, double u, double dt) {
    if (dt <= 0.0) return;
    double x1 = m->x1, x2 = m->x2, a1, a2, b1, b2, c1, c2, d1, d2;
    f(m, x1, x2, u, &a1, &a2);
    f(m, x1 + 0.5 * dt * a1, x2 + 0.5 * dt * a2, u, &b1, &b2);
    f(m, x1 + 0.5 * dt * b1, x2 + 0.5 * dt * b2, u, &c1, &c2);
    f(m, x1 + dt * c1, x2 + dt * c2, u, &d1, &d2);
    m->x1 = x1 + dt / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1);
    m->x2 = x2 + dt / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2);
}
