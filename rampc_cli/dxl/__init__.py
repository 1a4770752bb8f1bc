"""DYNAMIXEL: Protocol 2.0 packets, the XL430 servo model and the servo-bus emulator."""
