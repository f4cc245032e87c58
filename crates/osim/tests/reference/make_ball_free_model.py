"""Writes ball_free.osim: a FreeJoint body and a BallJoint child with offset, rotated joint
frames, to check BallJoint/FreeJoint coordinate and speed conventions against OpenSim."""
import opensim as osim

m = osim.Model()
m.setName("ball_free")
b1 = osim.Body("block", 2.0, osim.Vec3(0.1, 0.2, 0.05), osim.Inertia(0.1, 0.2, 0.15, 0.01, 0.02, 0.03))
b2 = osim.Body("link", 1.5, osim.Vec3(0.0, -0.3, 0.02), osim.Inertia(0.05, 0.02, 0.06, 0.001, -0.002, 0.003))
free = osim.FreeJoint("free", m.getGround(), osim.Vec3(0.1, 0.0, 0.0), osim.Vec3(0.2, 0.1, 0.0),
                      b1, osim.Vec3(0.0, 0.1, 0.0), osim.Vec3(0.0, 0.0, 0.3))
ball = osim.BallJoint("ball", b1, osim.Vec3(0.05, -0.2, 0.1), osim.Vec3(0.3, -0.2, 0.5),
                      b2, osim.Vec3(0.0, 0.25, 0.0), osim.Vec3(-0.1, 0.0, 0.2))
for b in (b1, b2):
    m.addBody(b)
for j in (free, ball):
    m.addJoint(j)
m.finalizeConnections()
m.printToXML("ball_free.osim")
