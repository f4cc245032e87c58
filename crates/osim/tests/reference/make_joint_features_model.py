"""Writes the purpose-built models of the joint features OpenSim users' models contain, to check
their semantics against OpenSim 4.6 (issue 20, item 2):

- joint_features.osim: a GimbalJoint (body-fixed X-Y-Z angles, u = q̇), an EllipsoidJoint (M's
  origin on the ellipsoid where M's z is the normal, u = ω_FM in F), a CustomJoint with
  non-orthogonal rotation and translation axes, an unused rotation axis at a constant non-zero
  angle, an unused translation axis at a constant offset and a spline-coupled translation, and
  three joints whose child frame is the body nearer ground (a PinJoint, a BallJoint and a
  CustomJoint), a FreeJoint whose child is ground and an EllipsoidJoint whose child frame is on
  the skew body, which OpenSim 4.x builds as reversed mobilizers;
- multi_coordinate_axis.osim: a CustomJoint with two translations that are functions of two
  coordinates (a MultivariatePolynomialFunction, and one wrapped in a MultiplierFunction as
  OpenSim's scaling writes it);
- reversed_3x.osim: a 3.x file whose CustomJoint to ground and BallJoint say
  `<reverse>true</reverse>`;
- coupled_rotations.osim: a walker knee (one coordinate on every axis) and a CustomJoint whose
  coordinates are listed in the other order than its rotation axes use them.

Run from this directory:  python3 make_joint_features_model.py
then python3 opensim_reference.py (joint_features is in its MODELS) and
python3 joint_features_reference.py (all three models, several states).
"""
import opensim as osim


def body(name, mass, com, inertia):
    return osim.Body(name, mass, osim.Vec3(*com), osim.Inertia(*inertia))


def axis(st, i, coords, direction, function):
    ta = st.updTransformAxis(i)
    names = osim.ArrayStr()
    for c in coords:
        names.append(c)
    ta.setCoordinateNames(names)
    ta.setAxis(osim.Vec3(*direction))
    ta.set_function(function)


def spline(xs, ys):
    f = osim.SimmSpline()
    for x, y in zip(xs, ys):
        f.addPoint(x, y)
    return f


def joint_features():
    m = osim.Model()
    m.setName("joint_features")
    g = m.getGround()
    gimbal_body = body("gimbal_body", 2.0, (0.1, 0.2, 0.05), (0.1, 0.2, 0.15, 0.01, 0.02, 0.03))
    ellipsoid_body = body("ellipsoid_body", 1.5, (0.0, -0.3, 0.02), (0.05, 0.02, 0.06, 0.001, -0.002, 0.003))
    skew_body = body("skew_body", 1.2, (0.05, -0.1, 0.03), (0.03, 0.04, 0.02, 0.002, 0.001, -0.003))
    reversed_pin_body = body("reversed_pin_body", 0.8, (0.02, -0.15, 0.0), (0.02, 0.01, 0.025, 0.0, 0.001, 0.0))
    reversed_ball_body = body("reversed_ball_body", 0.9, (-0.05, 0.1, 0.04), (0.015, 0.02, 0.01, 0.001, 0.0, 0.002))
    reversed_custom_body = body("reversed_custom_body", 1.1, (0.03, 0.05, -0.08), (0.04, 0.03, 0.05, -0.002, 0.001, 0.001))
    reversed_free_body = body("reversed_free_body", 1.3, (0.02, 0.1, -0.03), (0.03, 0.05, 0.04, 0.001, -0.002, 0.0))
    reversed_ellipsoid_body = body("reversed_ellipsoid_body", 0.7, (0.04, -0.02, 0.06), (0.01, 0.012, 0.008, 0.0, 0.001, -0.001))
    for b in (gimbal_body, ellipsoid_body, skew_body, reversed_pin_body, reversed_ball_body, reversed_custom_body,
              reversed_free_body, reversed_ellipsoid_body):
        m.addBody(b)

    gimbal = osim.GimbalJoint("gimbal", g, osim.Vec3(0.1, 0.0, 0.0), osim.Vec3(0.2, 0.1, 0.0),
                              gimbal_body, osim.Vec3(0.0, 0.1, 0.0), osim.Vec3(0.0, 0.0, 0.3))
    ellipsoid = osim.EllipsoidJoint("ellipsoid", gimbal_body, osim.Vec3(0.05, -0.2, 0.1), osim.Vec3(0.3, -0.2, 0.5),
                                    ellipsoid_body, osim.Vec3(0.0, 0.25, 0.0), osim.Vec3(-0.1, 0.0, 0.2),
                                    osim.Vec3(0.12, 0.08, 0.2))

    st = osim.SpatialTransform()
    axis(st, 0, ["skew_a"], (1.0, 0.2, 0.0), osim.LinearFunction(1.0, 0.0))
    axis(st, 1, ["skew_b"], (0.3, 1.0, 0.1), osim.LinearFunction(1.0, 0.0))
    axis(st, 2, [], (0.1, 0.0, 1.0), osim.Constant(0.3))
    axis(st, 3, ["skew_c"], (1.0, 0.0, 0.1), osim.LinearFunction(1.0, 0.0))
    axis(st, 4, ["skew_a"], (0.2, 1.0, 0.0), spline([-1.5, -0.5, 0.0, 0.7, 1.5], [-0.02, 0.01, 0.0, 0.03, 0.01]))
    axis(st, 5, [], (0.0, 0.1, 1.0), osim.Constant(0.02))
    skew = osim.CustomJoint("skew", ellipsoid_body, osim.Vec3(0.02, -0.3, 0.01), osim.Vec3(0.1, 0.2, -0.1),
                            skew_body, osim.Vec3(0.0, 0.1, 0.02), osim.Vec3(0.0, -0.2, 0.1), st)

    # Child frames on bodies already in the tree: OpenSim builds these mobilizers reversed.
    reversed_pin = osim.PinJoint("reversed_pin", reversed_pin_body, osim.Vec3(0.0, 0.1, 0.0), osim.Vec3(0.1, 0.0, 0.0),
                                 skew_body, osim.Vec3(0.0, -0.2, 0.1), osim.Vec3(0.0, 0.3, 0.0))
    reversed_ball = osim.BallJoint("reversed_ball", reversed_ball_body, osim.Vec3(0.05, -0.1, 0.0), osim.Vec3(0.0, 0.2, 0.3),
                                   gimbal_body, osim.Vec3(0.1, 0.1, -0.05), osim.Vec3(0.4, 0.0, -0.1))
    rst = osim.SpatialTransform()
    axis(rst, 0, ["reversed_custom_r"], (0.0, 0.0, 1.0), osim.LinearFunction(1.0, 0.0))
    axis(rst, 1, [], (1.0, 0.0, 0.0), osim.Constant(0.0))
    axis(rst, 2, [], (0.0, 1.0, 0.0), osim.Constant(0.0))
    axis(rst, 3, ["reversed_custom_r"], (1.0, 0.0, 0.0), spline([-2.0, -1.0, 0.0, 1.0, 2.0], [0.03, -0.01, 0.0, 0.02, -0.03]))
    axis(rst, 4, ["reversed_custom_t"], (0.0, 1.0, 0.0), osim.LinearFunction(1.0, 0.0))
    axis(rst, 5, [], (0.0, 0.0, 1.0), osim.Constant(0.0))
    reversed_custom = osim.CustomJoint("reversed_custom", reversed_custom_body, osim.Vec3(0.0, 0.2, 0.0), osim.Vec3(0.0, 0.1, 0.2),
                                       ellipsoid_body, osim.Vec3(-0.05, -0.1, 0.08), osim.Vec3(0.2, 0.0, 0.0), rst)
    # A second root whose FreeJoint names ground as its child, and an EllipsoidJoint whose
    # child frame is on the skew body: both reversed as well.
    reversed_free = osim.FreeJoint("reversed_free", reversed_free_body, osim.Vec3(0.0, -0.1, 0.05), osim.Vec3(0.1, 0.2, 0.0),
                                   g, osim.Vec3(0.3, 0.9, -0.2), osim.Vec3(0.0, -0.3, 0.1))
    reversed_ellipsoid = osim.EllipsoidJoint("reversed_ellipsoid", reversed_ellipsoid_body, osim.Vec3(0.01, 0.05, 0.0),
                                             osim.Vec3(0.0, 0.1, -0.2), skew_body, osim.Vec3(0.05, 0.0, -0.04),
                                             osim.Vec3(0.2, 0.3, 0.0), osim.Vec3(0.05, 0.09, 0.07))
    for j, names in ((reversed_free, ["reversed_free_rx", "reversed_free_ry", "reversed_free_rz",
                                      "reversed_free_tx", "reversed_free_ty", "reversed_free_tz"]),
                     (reversed_ellipsoid, ["reversed_ellipsoid_x", "reversed_ellipsoid_y", "reversed_ellipsoid_z"]),
                     (gimbal, ["gimbal_x", "gimbal_y", "gimbal_z"]),
                     (ellipsoid, ["ellipsoid_x", "ellipsoid_y", "ellipsoid_z"]),
                     (reversed_pin, ["reversed_pin_angle"]),
                     (reversed_ball, ["reversed_ball_x", "reversed_ball_y", "reversed_ball_z"])):
        for i, n in enumerate(names):
            j.upd_coordinates(i).setName(n)
    for j in (gimbal, ellipsoid, skew, reversed_pin, reversed_ball, reversed_custom, reversed_free, reversed_ellipsoid):
        m.addJoint(j)
    m.finalizeConnections()
    m.printToXML("joint_features.osim")


def multi_coordinate_axis():
    m = osim.Model()
    m.setName("multi_coordinate_axis")
    b1 = body("sled", 2.0, (0.1, 0.2, 0.05), (0.1, 0.2, 0.15, 0.01, 0.02, 0.03))
    b2 = body("arm", 1.0, (0.0, -0.3, 0.02), (0.05, 0.02, 0.06, 0.001, -0.002, 0.003))
    m.addBody(b1)
    m.addBody(b2)
    st = osim.SpatialTransform()
    axis(st, 0, ["sled_angle"], (0.0, 0.0, 1.0), osim.LinearFunction(1.0, 0.0))
    axis(st, 1, [], (1.0, 0.0, 0.0), osim.Constant(0.0))
    axis(st, 2, [], (0.0, 1.0, 0.0), osim.Constant(0.0))
    axis(st, 3, ["sled_x"], (1.0, 0.0, 0.0), osim.LinearFunction(1.0, 0.0))
    # Dimension 2, order 2: coefficients of 1, y, y², x, xy, x² (x = sled_angle, y = sled_x).
    poly = osim.MultivariatePolynomialFunction()
    poly.set_dimension(2)
    poly.set_order(2)
    c = osim.Vector(6, 0.0)
    for i, v in enumerate([0.01, 0.2, -0.1, 0.05, 0.03, -0.02]):
        c.set(i, v)
    poly.setCoefficients(c)
    axis(st, 4, ["sled_angle", "sled_x"], (0.0, 1.0, 0.0), poly)
    # A scaled model's form: OpenSim's scaling wraps translation functions in a MultiplierFunction.
    cubic = osim.MultivariatePolynomialFunction()
    cubic.set_dimension(2)
    cubic.set_order(3)
    c3 = osim.Vector(10, 0.0)
    for i, v in enumerate([0.02, -0.05, 0.01, 0.004, 0.03, -0.02, 0.006, 0.01, 0.002, -0.003]):
        c3.set(i, v)
    cubic.setCoefficients(c3)
    scaled = osim.MultiplierFunction()
    scaled.setFunction(cubic.clone())  # the MultiplierFunction adopts what it is given
    scaled.setScale(1.1)
    axis(st, 5, ["sled_x", "sled_angle"], (0.0, 0.2, 1.0), scaled)
    sled = osim.CustomJoint("sled", m.getGround(), osim.Vec3(0.1, 0.0, 0.0), osim.Vec3(0.2, 0.1, 0.0),
                            b1, osim.Vec3(0.0, 0.1, 0.0), osim.Vec3(0.0, 0.0, 0.3), st)
    arm = osim.PinJoint("arm", b1, osim.Vec3(0.05, -0.2, 0.1), osim.Vec3(0.3, -0.2, 0.5),
                        b2, osim.Vec3(0.0, 0.25, 0.0), osim.Vec3(-0.1, 0.0, 0.2))
    m.addJoint(sled)
    m.addJoint(arm)
    m.finalizeConnections()
    m.printToXML("multi_coordinate_axis.osim")


def polynomial(coefficients):
    f = osim.PolynomialFunction()
    v = osim.Vector(len(coefficients), 0.0)
    for i, c in enumerate(coefficients):
        v.set(i, c)
    f.setCoefficients(v)
    return f


def coupled_rotations():
    """A hip (one coordinate per rotation axis, in axis order), a walker knee (one coordinate on
    all three rotation axes and all three translations, polynomials as in
    RajagopalLaiUhlrich2023) and a CustomJoint whose coordinates are listed in the other order
    than the rotation axes that use them (the XML's `<coordinates>` list is swapped after
    printing)."""
    m = osim.Model()
    m.setName("coupled_rotations")
    femur = body("femur", 9.0, (0.0, -0.17, 0.0), (0.14, 0.04, 0.15, 0.0, 0.0, 0.0))
    tibia = body("tibia", 3.7, (0.0, -0.18, 0.0), (0.05, 0.005, 0.05, 0.0, 0.0, 0.0))
    foot = body("foot", 1.2, (0.1, 0.03, 0.0), (0.002, 0.005, 0.005, 0.0, 0.0, 0.0))
    for b in (femur, tibia, foot):
        m.addBody(b)
    hst = osim.SpatialTransform()
    axis(hst, 0, ["hip_flexion"], (0, 0, 1), osim.LinearFunction(1.0, 0.0))
    axis(hst, 1, ["hip_adduction"], (1, 0, 0), osim.LinearFunction(1.0, 0.0))
    axis(hst, 2, ["hip_rotation"], (0, 1, 0), osim.LinearFunction(1.0, 0.0))
    for i, d in ((3, (1, 0, 0)), (4, (0, 1, 0)), (5, (0, 0, 1))):
        axis(hst, i, [], d, osim.Constant(0.0))
    hip = osim.CustomJoint("hip", m.getGround(), osim.Vec3(0.0, 1.0, 0.0), osim.Vec3(0.0, 0.0, 0.0),
                           femur, osim.Vec3(0.0, 0.0, 0.0), osim.Vec3(0.0, 0.0, 0.0), hst)
    kst = osim.SpatialTransform()
    axis(kst, 0, ["knee_angle"], (1, 0, 0), osim.LinearFunction(1.0, 0.0))
    axis(kst, 1, ["knee_angle"], (0, 0, 1),
         polynomial([0.010832094539863, -0.025218325501241, -0.032847810398852, 0.079100011967027, 0.0]))
    axis(kst, 2, ["knee_angle"], (0, 1, 0),
         polynomial([0.025165762727423, -0.16948005139054, 0.369499348688249, 0.0]))
    axis(kst, 3, ["knee_angle"], (1, 0, 0),
         polynomial([0.000159044787885, -0.001015149915669, 0.001817510974968, 2.64142664519923e-05, 0.0]))
    axis(kst, 4, ["knee_angle"], (0, 1, 0),
         polynomial([-0.000579687805234, 0.005079765745626, -0.011442375726364, 0.003936908668844, 0.0]))
    axis(kst, 5, ["knee_angle"], (0, 0, 1),
         polynomial([0.001208086889206, -0.004453611224706, 0.000611649407298, 0.006265429606387, 0.0]))
    knee = osim.CustomJoint("walker_knee", femur, osim.Vec3(-0.005, -0.39, 0.0), osim.Vec3(0.0, 0.0, 0.0),
                            tibia, osim.Vec3(0.0, 0.0, 0.0), osim.Vec3(0.0, 0.0, 0.0), kst)
    sst = osim.SpatialTransform()
    axis(sst, 0, ["swapped_a"], (0.1, 0.0, 1.0), osim.LinearFunction(1.0, 0.0))
    axis(sst, 1, ["swapped_b"], (1.0, 0.2, 0.0), osim.LinearFunction(1.0, 0.0))
    axis(sst, 2, ["swapped_a"], (0.0, 1.0, 0.0), polynomial([0.3, 0.1]))
    for i, d in ((3, (1, 0, 0)), (4, (0, 1, 0)), (5, (0, 0, 1))):
        axis(sst, i, [], d, osim.Constant(0.0))
    swapped = osim.CustomJoint("swapped", tibia, osim.Vec3(0.0, -0.43, 0.0), osim.Vec3(0.0, 0.0, 0.0),
                               foot, osim.Vec3(-0.05, 0.04, 0.0), osim.Vec3(0.0, 0.0, 0.0), sst)
    for j in (hip, knee, swapped):
        m.addJoint(j)
    m.finalizeConnections()
    m.printToXML("coupled_rotations.osim")
    with open("coupled_rotations.osim") as f:
        text = f.read()
    a0 = text.index('<Coordinate name="swapped_a">')
    b0 = text.index('<Coordinate name="swapped_b">')
    b1 = text.index("</Coordinate>", b0) + len("</Coordinate>")
    a_block = text[a0:text.index("</Coordinate>", a0) + len("</Coordinate>")]
    b_block = text[b0:b1]
    text = text[:a0] + b_block + text[a0 + len(a_block):b0] + a_block + text[b1:]
    with open("coupled_rotations.osim", "w") as f:
        f.write(text)


def coordinate_3x(name, motion_type):
    return f"""<Coordinate name="{name}"><motion_type>{motion_type}</motion_type>
<default_value>0</default_value><default_speed_value>0</default_speed_value>
<range>-2 2</range><clamped>false</clamped><locked>false</locked></Coordinate>"""


def body_3x(name, mass, com, inertia, joint):
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    return f"""<Body name="{name}"><mass>{mass}</mass><mass_center>{com}</mass_center>
<inertia_xx>{ixx}</inertia_xx><inertia_yy>{iyy}</inertia_yy><inertia_zz>{izz}</inertia_zz>
<inertia_xy>{ixy}</inertia_xy><inertia_xz>{ixz}</inertia_xz><inertia_yz>{iyz}</inertia_yz>
<Joint>{joint}</Joint></Body>"""


def joint_3x(kind, name, parent, frames, coordinates, reverse, extra=""):
    lp, op, lc, oc = frames
    coords = "".join(coordinate_3x(n, t) for n, t in coordinates)
    return f"""<{kind} name="{name}"><parent_body>{parent}</parent_body>
<location_in_parent>{lp}</location_in_parent><orientation_in_parent>{op}</orientation_in_parent>
<location>{lc}</location><orientation>{oc}</orientation>
<CoordinateSet><objects>{coords}</objects></CoordinateSet>
<reverse>{str(reverse).lower()}</reverse>{extra}</{kind}>"""


def transform_axis_3x(name, coordinate, axis, function):
    return f"""<TransformAxis name="{name}"><coordinates>{coordinate}</coordinates>
<axis>{axis}</axis><function>{function}</function></TransformAxis>"""


def reversed_3x():
    """A 3.x file (written as text: OpenSim 4.6 writes only 4.x) with `<reverse>true</reverse>`
    joints, which OpenSim 4.x reads by swapping the joint's parent and child frames. Numbers
    have at most six significant digits, which OpenSim's upgrade on load keeps exactly."""
    linear = "<LinearFunction><coefficients>1 0</coefficients></LinearFunction>"
    constant = "<Constant><value>0</value></Constant>"
    spline = ("<SimmSpline><x>-2 -1 0 1 2</x><y>0.03 -0.01 0 0.02 -0.03</y></SimmSpline>")
    axes = "".join([
        transform_axis_3x("rotation1", "shank_angle", "0 0 1", linear),
        transform_axis_3x("rotation2", "", "1 0 0", constant),
        transform_axis_3x("rotation3", "", "0 1 0", constant),
        transform_axis_3x("translation1", "shank_angle", "1 0 0", spline),
        transform_axis_3x("translation2", "shank_slide", "0 1 0", linear),
        transform_axis_3x("translation3", "", "0 0 1", constant),
    ])
    shank = joint_3x("CustomJoint", "shank_ground", "ground",
                     ("0.1 0.9 0", "0.1 0 0.2", "0 0.2 0.05", "0 0.3 0"),
                     [("shank_angle", "rotational"), ("shank_slide", "translational")], True,
                     f"<SpatialTransform>{axes}</SpatialTransform>")
    ankle = joint_3x("PinJoint", "ankle", "shank",
                     ("0 -0.4 0", "0 0 0.1", "0.05 0.02 0", "0.2 0 0"),
                     [("ankle_angle", "rotational")], False)
    toe = joint_3x("BallJoint", "toe_ball", "foot",
                   ("0.15 -0.03 0.01", "0.3 0.1 0", "-0.02 0 0.01", "0 0.2 -0.1"),
                   [("toe_x", "rotational"), ("toe_y", "rotational"), ("toe_z", "rotational")], True)
    bodies = "".join([
        """<Body name="ground"><mass>0</mass><mass_center>0 0 0</mass_center><Joint /></Body>""",
        body_3x("shank", 3.5, "0.01 -0.2 0.02", (0.05, 0.01, 0.05, 0.001, 0.002, -0.001), shank),
        body_3x("foot", 1.2, "0.06 0.02 -0.01", (0.003, 0.01, 0.009, 0.0005, 0, 0.001), ankle),
        body_3x("toes", 0.3, "0.02 0 0.01", (0.0004, 0.0008, 0.0006, 0, 0.0001, 0), toe),
    ])
    text = f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="30000">
<Model name="reversed_3x"><gravity>0 -9.80665 0</gravity>
<BodySet><objects>{bodies}</objects></BodySet>
</Model>
</OpenSimDocument>
"""
    with open("reversed_3x.osim", "w") as f:
        f.write(text)


if __name__ == "__main__":
    joint_features()
    multi_coordinate_axis()
    reversed_3x()
    coupled_rotations()
