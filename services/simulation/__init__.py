"""The simulation service's core: MuJoCo physics of the NAO and the Jaco2, command safety, pacing, rendering."""
