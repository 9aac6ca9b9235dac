"""QP data from the generated C equals the QP CasADi builds in Python, in OSQP's CSC order."""

import numpy as np


def test_c_qp_data_equals_casadi(functions, solver, vectors):
    for p in vectors[::20]:
        c = solver.qp_data(p)
        py = functions.qp_data(p=p)
        for name, key in (("P", "P_x"), ("A", "A_x")):
            expected = np.asarray(py[name].nonzeros())
            assert c[key].shape == expected.shape
            np.testing.assert_array_max_ulp(c[key], expected, maxulp=4)
        for name in ("q", "l", "u"):
            np.testing.assert_array_max_ulp(c[name], np.asarray(py[name]).ravel(), maxulp=4)

