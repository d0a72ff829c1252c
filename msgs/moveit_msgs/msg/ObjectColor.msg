# ObjectColor: Colour of a scene object or link.
string id
std_msgs/ColorRGBA color
