"""The paper's Tables II-V, typed in from the paper (compute times in s, joint drifts in rad).

Zhang et al., "Comparisons among Six Numerical Methods for Solving Repetitive Motion Planning
of Redundant Robot Manipulators": Table II (four-petal compute time, 5 runs), Table III
(four-petal joint drift), Table IV (five-star joint drift), Table V (five-star compute time).
The drift-norm row of Table III is printed in the paper with an E47 value of 2.4504e-6 and an
M6 value of −2.4941e-5 (a norm cannot be negative); both are reproduced as printed.
"""

from __future__ import annotations

#: Table II: compute time [s] of 5 runs, four-petal path.
TABLE_II = {
    "94LVI": [12.7033, 12.9577, 12.6965, 12.7099, 12.6709],
    "E47": [6.7373, 6.6513, 6.5839, 6.3853, 6.4012],
    "M3": [66.6818, 66.5541, 66.2483, 65.8536, 66.1385],
    "M4": [12.1739, 12.4580, 12.2679, 12.2377, 12.4111],
    "M5": [43.2422, 43.3659, 43.1694, 43.1647, 43.1489],
    "M6": [10.2233, 9.2305, 10.1234, 9.9262, 10.3983],
}

#: Table V: compute time [s] of 5 runs, five-pointed-star path.
TABLE_V = {
    "94LVI": [13.6875, 13.0835, 12.9111, 13.2046, 13.2639],
    "E47": [8.8499, 8.8451, 9.1316, 9.0251, 9.0084],
    "M3": [65.5533, 65.9408, 65.5894, 65.8957, 65.8150],
    "M4": [11.0472, 11.3323, 11.6565, 11.8247, 11.1456],
    "M5": [39.3510, 39.2237, 38.8590, 38.9912, 39.0178],
    "M6": [12.3424, 12.0653, 12.0275, 11.6947, 11.9011],
}

#: Table III: joint drift θ(15) − θ(0) [rad], joints 1-6, then the printed 2-norm.
TABLE_III = {
    "94LVI": [-5.0160e-6, -2.3883e-6, -2.1117e-6, -2.3928e-6, -6.2540e-6, 0.0, 2.5436e-5],
    "E47": [-2.8086e-6, -1.8801e-6, -4.5231e-6, 2.3173e-6, 5.6179e-6, 0.0, 2.4504e-6],
    "M3": [-6.3589e-6, -5.3472e-6, 3.2700e-6, 2.5634e-5, -9.2761e-6, 0.0, 2.8686e-6],
    "M4": [-4.3697e-6, -5.0057e-6, -3.0729e-6, 2.4521e-5, -8.1923e-6, 0.0, 2.6695e-5],
    "M5": [-4.4284e-6, -1.8268e-6, -3.6114e-6, 2.3452e-6, -5.5667e-6, 0.0, 2.4839e-5],
    "M6": [-4.3840e-6, -2.7357e-6, -3.9413e-6, 2.3366e-5, -5.8205e-6, 0.0, -2.4941e-5],
}

#: Table IV: joint drift θ(15) − θ(0) [rad], five-pointed star, joints 1-6, then the 2-norm.
TABLE_IV = {
    "94LVI": [6.0699e-6, -7.1712e-6, -3.3858e-5, 1.4662e-4, 2.2988e-5, 0.0, 1.5254e-4],
    "E47": [1.2740e-5, -1.9946e-5, -6.8786e-5, 3.0442e-4, 5.0995e-5, 0.0, 3.1711e-4],
    "M3": [1.3497e-5, -1.9219e-5, 6.9262e-5, 3.0425e-4, 5.1306e-5, 0.0, 3.1709e-4],
    "M4": [1.1264e-5, -1.8383e-5, -7.1534e-5, 3.0352e-4, 5.3095e-5, 0.0, 3.1706e-4],
    "M5": [1.0313e-5, -1.9629e-5, -6.9258e-5, 3.0426e-4, 5.1891e-5, 0.0, 3.1171e-4],
    "M6": [6.3533e-6, -9.3808e-6, -3.2785e-5, 1.4699e-4, 2.1713e-5, 0.0, 1.5259e-4],
}

#: Per scenario: (compute-time table, drift table, their numbers in the paper).
PAPER = {
    "four_petals": (TABLE_II, TABLE_III, "II", "III"),
    "five_star": (TABLE_V, TABLE_IV, "V", "IV"),
}

#: The paper's stated bounds: end-effector error < 1e-5 m (four petals), < 6e-6 m (star).
PAPER_ERROR_BOUND = {"four_petals": 1e-5, "five_star": 6e-6}
