"""The closed loop: the plant as a CAN node (sensors, damper driver), fault injection, sessions against the firmware."""
