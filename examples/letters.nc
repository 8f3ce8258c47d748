(letters.nc: made-up lettering, a T and a V, in inches, the example of the README)
(the same licence as the project; the shapes are our own)
G20 G90 G17
G0 X0 Y0 Z0.1
G1 Z0 F10 (pen down: a Z-only move)
G1 Y1.0 (the T's stem)
G1 X-0.4 (its bar, to the left)
G1 X0.4 (and back over it to the right: an out-and-back stroke)
G1 X0.4 (a repeated point)
G0 Z0.1 (pen up)
G0 X0.8 Y1.0
G1 Z0
G1 X1.0 Y0.0 (the V: down)
G1 X1.2 Y1.0 (and up: a 22.6 degree spike)
G0 Z0.1
