"""Physical constants (defined once)."""

import math

#: Vacuum permeability [H/m] (the pre-2019 exact value; the SI 2019 value
#: differs by 5e-10 relative, far below every tolerance here).
MU0 = 4e-7 * math.pi
NU0 = 1.0 / MU0
