"""Build this team's station as a bellshadow_msgs GroundStation and print it, read back."""
from rclpy.serialization import deserialize_message, serialize_message

from bellshadow_msgs.msg import GroundStation


def main() -> None:
    """Print the station's id and position as read back from its serialised message."""
    station = GroundStation(id="ottawa", latitude_deg=45.42, longitude_deg=-75.70,
                            height_m=70.0)
    back = deserialize_message(serialize_message(station), GroundStation)
    print(f"station {back.id} {back.latitude_deg:.2f} {back.longitude_deg:.2f} "
          f"{back.height_m:.1f}")


if __name__ == "__main__":
    main()
