"""Modified nodal analysis of a list of primitive elements.

Unknowns x: every node voltage except ground, then one branch current per voltage
source (independent or controlled). The system is  A x = S z + B f(E x):  A holds
resistor conductances, source incidences and (for a transient step h) the capacitor
companion conductances 2C/h (trapezoidal rule, SPICE's default); z = [companion history
current of each capacitor; u (the DAC); 1]; f are the nonlinear laws and E picks their
controlling voltages.
"""

from __future__ import annotations

import numpy as np

from circuit.elements import (
    GROUND,
    LAW_PRODUCT_TANH,
    LAW_SAT,
    Cap,
    Element,
    ISrc,
    NlCurrent,
    NlVoltage,
    Res,
    VSrc,
)
from circuit.kernel import eval_laws


class Mna:
    """Index maps and constant matrices of one circuit."""

    def __init__(self, elements: list[Element]) -> None:
        self.elements = elements
        nodes: dict[str, int] = {}

        def node(name: str) -> None:
            if name != GROUND and name not in nodes:
                nodes[name] = len(nodes)

        for e in elements:
            node(e.a)
            node(e.b)
            if isinstance(e, NlCurrent | NlVoltage):
                for p, n in e.law.controls:
                    node(p)
                    node(n)
        self.nodes = nodes
        branches = [e for e in elements if isinstance(e, VSrc | NlVoltage)]
        self.branch = {e.name: len(nodes) + i for i, e in enumerate(branches)}
        self.n = len(nodes) + len(branches)
        self.caps = [e for e in elements if isinstance(e, Cap)]
        self.nonlinear = [e for e in elements if isinstance(e, NlCurrent | NlVoltage)]
        controls: dict[tuple[str, str], int] = {}
        for e in self.nonlinear:
            for pn in e.law.controls:
                controls.setdefault(pn, len(controls))
        self.controls = controls
        nf, nc, ncap = len(self.nonlinear), len(controls), len(self.caps)
        self.ftype = np.array([e.law.kind for e in self.nonlinear], dtype=np.int64)
        self.fpar = np.zeros((nf, 4))
        self.fctrl = np.zeros((nf, 3), dtype=np.int64)
        for k, e in enumerate(self.nonlinear):
            self.fpar[k, :len(e.law.params)] = e.law.params
            for m, pn in enumerate(e.law.controls):
                self.fctrl[k, m] = controls[pn]
        n = self.n
        self.E = np.zeros((nc, n))
        for (p, q), i in controls.items():
            self._add(self.E, i, p, 1.0)
            self._add(self.E, i, q, -1.0)
        self.D = np.zeros((ncap, n))  # capacitor voltages V(a) - V(b)
        for j, cap in enumerate(self.caps):
            self._add(self.D, j, cap.a, 1.0)
            self._add(self.D, j, cap.b, -1.0)
        self.G = np.zeros((n, n))
        self.S = np.zeros((n, ncap + 2))  # columns: cap history currents, u, 1
        self.B = np.zeros((n, nf))
        iu, i1 = ncap, ncap + 1
        for e in elements:
            if isinstance(e, Res):
                self._stamp_g(self.G, e.a, e.b, 1.0 / e.ohm)
            elif isinstance(e, ISrc):
                self._add_row(self.S, e.a, i1, -e.amp)
                self._add_row(self.S, e.b, i1, e.amp)
            elif isinstance(e, VSrc | NlVoltage):
                k = self.branch[e.name]
                for node_name, sign in ((e.a, 1.0), (e.b, -1.0)):
                    if node_name != GROUND:
                        self.G[nodes[node_name], k] += sign
                        self.G[k, nodes[node_name]] += sign
                if isinstance(e, VSrc):
                    self.S[k, iu if e.dac else i1] += 1.0 if e.dac else e.volt
                else:
                    self.B[k, self.nonlinear.index(e)] = 1.0
            elif isinstance(e, NlCurrent):
                j = self.nonlinear.index(e)
                self._add_row(self.B, e.a, j, -1.0)
                self._add_row(self.B, e.b, j, 1.0)
        for j, cap in enumerate(self.caps):  # history current source into a, out of b
            self._add_row(self.S, cap.a, j, 1.0)
            self._add_row(self.S, cap.b, j, -1.0)

    # -- stamping helpers -------------------------------------------------------------
    def _add(self, M: np.ndarray, row: int, node_name: str, v: float) -> None:
        if node_name != GROUND:
            M[row, self.nodes[node_name]] += v

    def _add_row(self, M: np.ndarray, node_name: str, col: int, v: float) -> None:
        if node_name != GROUND:
            M[self.nodes[node_name], col] += v

    def _stamp_g(self, M: np.ndarray, a: str, b: str, g: float) -> None:
        ia = self.nodes.get(a, -1)
        ib = self.nodes.get(b, -1)
        if ia >= 0:
            M[ia, ia] += g
        if ib >= 0:
            M[ib, ib] += g
        if ia >= 0 and ib >= 0:
            M[ia, ib] -= g
            M[ib, ia] -= g

    def row(self, node_name: str) -> np.ndarray:
        """A row vector picking V(node) out of x."""
        r = np.zeros(self.n)
        self._add(r[None, :], 0, node_name, 1.0)
        return r

    # -- matrices -----------------------------------------------------------------------
    def transient_matrix(self, h_s: float) -> np.ndarray:
        """A for a trapezoidal step h: G plus 2C/h between each capacitor's nodes."""
        A = self.G.copy()
        for cap in self.caps:
            self._stamp_g(A, cap.a, cap.b, 2.0 * cap.farad / h_s)
        return A

    def laws(self, c: np.ndarray, unsaturated: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(f, df/dc as a dense n_f x n_c matrix) at controls c. `unsaturated`: the tanh
        stages without their slew limit (isat x 1e9), a smooth start for Newton."""
        nf, nc = len(self.ftype), len(self.controls)
        f = np.zeros(nf)
        d = np.zeros((nf, 3))
        fpar = self.fpar
        if unsaturated:
            fpar = fpar.copy()
            fpar[self.ftype != LAW_SAT, 0] *= 1e9
        eval_laws(self.ftype, fpar, self.fctrl, c, f, d)
        Dfc = np.zeros((nf, nc))
        for k in range(nf):
            for m in range(3 if self.ftype[k] == LAW_PRODUCT_TANH else 1):
                Dfc[k, self.fctrl[k, m]] += d[k, m]
        return f, Dfc

    def linear_laws(self) -> tuple[np.ndarray, np.ndarray]:
        """(f0, J0): every law replaced by its small-signal line, f ~ f0 + J0 c (tanh
        stages unsaturated, product terms dropped, clamps open): a Newton start that
        keeps high-gain stages out of saturation, as SPICE's source stepping does."""
        nf, nc = len(self.ftype), len(self.controls)
        f0, J0 = np.zeros(nf), np.zeros((nf, nc))
        for k, t in enumerate(self.ftype):
            gm = self.fpar[k, 1]
            if t == LAW_PRODUCT_TANH:
                f0[k] = gm * self.fpar[k, 3]
                J0[k, self.fctrl[k, 2]] = gm
            elif t == LAW_SAT:
                J0[k, self.fctrl[k, 0]] = 1.0
            else:
                f0[k] = gm * self.fpar[k, 2]
                J0[k, self.fctrl[k, 0]] = gm
        return f0, J0


def newton_dense(A: np.ndarray, b: np.ndarray, B: np.ndarray, E: np.ndarray, mna: Mna,
                 tol: float = 1e-13, max_it: int = 100) -> np.ndarray:
    """Solve A x = b + B f(E x) by damped dense Newton (used for initial conditions):
    from the small-signal solution, first without slew saturation, then with it."""
    f0, J0 = mna.linear_laws()
    x = np.linalg.solve(A - B @ J0 @ E, b + B @ f0)
    for unsat in (True, False):
        x = _newton(A, b, B, E, lambda c, u=unsat: mna.laws(c, u), x, tol, max_it)
    return x


def _newton(A, b, B, E, laws, x, tol, max_it):
    for _ in range(max_it):
        f, Dfc = laws(E @ x)
        res = A @ x - b - B @ f
        J = A - B @ Dfc @ E
        dx = np.linalg.solve(J, -res)
        step = np.max(np.abs(dx))
        if step > 1.0:  # limit each update to 1 V, as SPICE limits junction steps
            dx /= step
        x = x + dx
        if step < tol:
            return x
    raise RuntimeError("initial-condition Newton did not converge")
