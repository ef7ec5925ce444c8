// A three-layer bending actuator: a passive silicone base (0 <= Z <= passive_mm), then two
// electroded fibre-reinforced layers sharing the electrode between them: the lower one with
// its fibres at +-theta, the upper one at 90 deg (the angles are set in the case file).
// Transfinite rectangles extruded through the layers, second order -> 20-node hexahedra.

length_mm = DefineNumber[50, Name "Parameters/length_mm"];
width_mm = DefineNumber[10, Name "Parameters/width_mm"];
passive_mm = DefineNumber[0.5, Name "Parameters/passive_mm"];
active_mm = DefineNumber[0.25, Name "Parameters/active_mm"];
elements_length = DefineNumber[40, Name "Parameters/elements_length"];
elements_width = DefineNumber[4, Name "Parameters/elements_width"];
elements_layer = DefineNumber[2, Name "Parameters/elements_layer"];

Point(1) = {0, 0, 0};
Point(2) = {length_mm, 0, 0};
Point(3) = {length_mm, width_mm, 0};
Point(4) = {0, width_mm, 0};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 1};                  // the clamped edge X = 0
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
Transfinite Curve{1, 3} = elements_length + 1;
Transfinite Curve{2, 4} = elements_width + 1;
Transfinite Surface{1};
Recombine Surface{1};

// Extrude returns: [top surface, volume, side surfaces in the order of the loop's curves]
b[] = Extrude {0, 0, passive_mm} { Surface{1}; Layers{elements_layer}; Recombine; };
m[] = Extrude {0, 0, active_mm} { Surface{b[0]}; Layers{elements_layer}; Recombine; };
t[] = Extrude {0, 0, active_mm} { Surface{m[0]}; Layers{elements_layer}; Recombine; };

Physical Volume("passive") = {b[1]};
Physical Volume("active_pm") = {m[1]};
Physical Volume("active_90") = {t[1]};
Physical Surface("clamp") = {b[5], m[5], t[5]};
Physical Surface("tip") = {b[3], m[3], t[3]};
// the electrode planes (the potential model's [[electrode]] sets; the nominal-field case
// does not use them): the top of the base, the shared middle plane, the top face
Physical Surface("bottom_electrode") = {b[0]};
Physical Surface("middle_electrode") = {m[0]};
Physical Surface("top_electrode") = {t[0]};
