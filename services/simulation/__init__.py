"""The simulation service: MuJoCo physics of the NAO and the Jaco2, command safety, pacing, rendering; one instance per robot."""
