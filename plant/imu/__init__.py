"""The localisation module's IMU (docs/imu.md): the world's truth at the IMU site, the
sensor's errors, and the ADIS16405 part as an SPI slave on the master's CS6."""
