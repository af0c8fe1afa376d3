"""MuJoCo simulation of the eye-in-hand scan: world, robot control, camera and noise, trajectory."""
