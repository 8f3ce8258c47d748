(strokes_arcs.nc: a made-up contour in millimetres with G2/G3 arcs, for mk3s_control's tests)
(the same licence as the project; the shape is our own)
G21 G90 G17
G0 X0 Y0 Z2
G1 Z0 F200
G1 X10
G3 X20 Y10 I0 J10 (counter-clockwise quarter, radius 10)
G1 Y20
G2 X10 Y30 I0 J10 (clockwise quarter)
G1 X0
G1 X0 (a repeated point)
G1 X10 (out and back)
G0 Z2
