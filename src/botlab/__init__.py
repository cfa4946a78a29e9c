"""botlab: the ROB 550 BotLab autonomy stack for the MBot, in Python, with a simulated MBot."""

__version__ = "0.1.0"
