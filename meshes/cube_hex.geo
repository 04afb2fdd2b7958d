// Unit cube, structured hexahedra 6 x 6 x 6 by extrusion, tags for the six faces.
// Regenerate: gmsh -3 -format msh41 cube_hex.geo -o cube_hex.msh
Point(1) = {0, 0, 0}; Point(2) = {1, 0, 0}; Point(3) = {1, 1, 0}; Point(4) = {0, 1, 0};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4}; Plane Surface(1) = {1};
Transfinite Curve{1, 2, 3, 4} = 7; Transfinite Surface{1}; Recombine Surface{1};
out[] = Extrude {0, 0, 1} { Surface{1}; Layers{6}; Recombine; };
// out[0] top, out[1] volume, out[2..5] sides along lines 1..4.
Physical Surface("zmin") = {1}; Physical Surface("zmax") = {out[0]};
Physical Surface("ymin") = {out[2]}; Physical Surface("xmax") = {out[3]};
Physical Surface("ymax") = {out[4]}; Physical Surface("xmin") = {out[5]};
Physical Volume("block") = {out[1]};
