// Unit cube, unstructured tetrahedra (h = 0.2), tags for the six faces.
// Regenerate: gmsh -3 -format msh41 cube_tet.geo -o cube_tet.msh
SetFactory("OpenCASCADE");
Box(1) = {0, 0, 0, 1, 1, 1};
Mesh.CharacteristicLengthMax = 0.2;
Physical Surface("xmin") = {1}; Physical Surface("xmax") = {2};
Physical Surface("ymin") = {3}; Physical Surface("ymax") = {4};
Physical Surface("zmin") = {5}; Physical Surface("zmax") = {6};
Physical Volume("rock") = {1};
