"""policy-inference service (training host): the Jaco2 reach environment, human motion rules and the DDPG+HER policy."""
