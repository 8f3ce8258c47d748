(strokes_square.nc: a 20 mm square in millimetres, written for mk3s_control's tests)
(licence: same as the project; the shapes are made up)
G21 G90 G17
G0 X0 Y0 Z5
G1 Z0 F300
G1 X20
G1 Y20
G1 X0
G1 Y0
G0 Z5
