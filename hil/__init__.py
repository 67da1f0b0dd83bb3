"""ehss hardware-in-the-loop: the simulated plant, closed-loop runs and the CAN bench."""
