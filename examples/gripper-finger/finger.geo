// A tapered gripper finger: a bilayer strip (passive silicone below, fibre-reinforced active
// layer above) whose width tapers from root_width_mm at the clamp (X = 0) to tip_width_mm at
// X = length_mm. The upper layer is cut at X = electrode_length_mm: the root segment is the
// electroded, fibre-reinforced active layer; beyond it the upper layer is a soft pad without
// electrodes (a segmented electrode: only part of the finger is driven).
// Meshed by frde with gmsh: transfinite quadrilaterals extruded through the layers, second
// order -> 20-node hexahedra.

length_mm = DefineNumber[60, Name "Parameters/length_mm"];
root_width_mm = DefineNumber[10, Name "Parameters/root_width_mm"];
tip_width_mm = DefineNumber[5, Name "Parameters/tip_width_mm"];
electrode_length_mm = DefineNumber[40, Name "Parameters/electrode_length_mm"];
passive_mm = DefineNumber[0.25, Name "Parameters/passive_mm"];
active_mm = DefineNumber[0.25, Name "Parameters/active_mm"];
elements_root = DefineNumber[24, Name "Parameters/elements_root"];
elements_tip = DefineNumber[12, Name "Parameters/elements_tip"];
elements_width = DefineNumber[2, Name "Parameters/elements_width"];
elements_layer = DefineNumber[2, Name "Parameters/elements_layer"];

xe = electrode_length_mm;
we = root_width_mm + (tip_width_mm - root_width_mm) * xe / length_mm;  // width at the cut

Point(1) = {0, -root_width_mm / 2, 0};
Point(2) = {xe, -we / 2, 0};
Point(3) = {length_mm, -tip_width_mm / 2, 0};
Point(4) = {length_mm, tip_width_mm / 2, 0};
Point(5) = {xe, we / 2, 0};
Point(6) = {0, root_width_mm / 2, 0};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 5};
Line(5) = {5, 6};
Line(6) = {6, 1};
Line(7) = {2, 5};
Curve Loop(1) = {1, 7, 5, 6};   // root segment: its 4th side (curve 6) is the clamp X = 0
Plane Surface(1) = {1};
Curve Loop(2) = {2, 3, 4, -7};  // tip segment: its 2nd side (curve 3) is the tip X = L
Plane Surface(2) = {2};
Transfinite Curve{1, 5} = elements_root + 1;
Transfinite Curve{2, 4} = elements_tip + 1;
Transfinite Curve{3, 6, 7} = elements_width + 1;
Transfinite Surface{1, 2};
Recombine Surface{1, 2};

// Extrude returns: [top surface, volume, side surfaces in the order of the loop's curves]
p1[] = Extrude {0, 0, passive_mm} { Surface{1}; Layers{elements_layer}; Recombine; };
p2[] = Extrude {0, 0, passive_mm} { Surface{2}; Layers{elements_layer}; Recombine; };
a1[] = Extrude {0, 0, active_mm} { Surface{p1[0]}; Layers{elements_layer}; Recombine; };
a2[] = Extrude {0, 0, active_mm} { Surface{p2[0]}; Layers{elements_layer}; Recombine; };

Physical Volume("passive") = {p1[1], p2[1]};
Physical Volume("active_root") = {a1[1]};
Physical Volume("tip_pad") = {a2[1]};
Physical Surface("clamp") = {p1[5], a1[5]};
Physical Surface("tip") = {p2[3], a2[3]};
