//! The one integration-test binary; each module covers one area.
mod dataset_doc;
mod five_point_sim;
mod robot_link;
mod sensor_link;
