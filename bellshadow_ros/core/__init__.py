"""The physics core: orbits, link geometry, channel, clicks, counts, Bell statistics, shadows.

Plain numpy (plus Skyfield for time and orbits); this package never imports rclpy.
"""
