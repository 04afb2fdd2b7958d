// Unit square in two layers split at x = 1/2 ("left", "right"), structured
// quadrilaterals 10 x 20 per layer. Regenerate:
// gmsh -2 -format msh41 square_quad_layers.geo -o square_quad_layers.msh
Point(1) = {0, 0, 0}; Point(2) = {0.5, 0, 0}; Point(3) = {1, 0, 0};
Point(4) = {1, 1, 0}; Point(5) = {0.5, 1, 0}; Point(6) = {0, 1, 0};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 5};
Line(5) = {5, 6}; Line(6) = {6, 1}; Line(7) = {2, 5};
Curve Loop(1) = {1, 7, 5, 6}; Plane Surface(1) = {1};
Curve Loop(2) = {2, 3, 4, -7}; Plane Surface(2) = {2};
Transfinite Curve{1, 2, 4, 5} = 11; Transfinite Curve{3, 6, 7} = 21;
Transfinite Surface{1}; Transfinite Surface{2};
Recombine Surface{1, 2};
Physical Curve("xmin") = {6}; Physical Curve("xmax") = {3};
Physical Curve("ymin") = {1, 2}; Physical Curve("ymax") = {4, 5};
Physical Surface("left") = {1}; Physical Surface("right") = {2};
