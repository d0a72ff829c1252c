# LinkPadding: Padding of one link's collision geometry.
string link_name
float64 padding
