// A C interface to nav2's AMCL core (nav2_amcl: pf, map, laser and motion models), for timing
// its update beside botlab's on the same map, scan and particle count. Compiled at benchmark
// time against the sources of the `amcl` package's source distribution (see
// botlab/bench/nav2.py); nothing of nav2 is kept here.
//
// One update is what nav2's AmclNode does per scan: the differential motion model's odometry
// update, the laser model's sensor update (beam model or likelihood field), then
// pf_update_resample (KLD-sampling resample; min = max particles keeps the count fixed).

#include <cstdlib>
#include <cstring>
#include <memory>

#include "nav2_amcl/map/map.hpp"
#include "nav2_amcl/motion_model/differential_motion_model.hpp"
#include "nav2_amcl/pf/pf.hpp"
#include "nav2_amcl/sensors/laser/laser.hpp"

using namespace nav2_amcl;

namespace {

struct Harness {
  map_t * map = nullptr;
  pf_t * pf = nullptr;
  std::unique_ptr<Laser> laser;
  DifferentialMotionModel motion;
  pf_vector_t odom{};
  bool moved = false;
  double (*ranges)[2] = nullptr;
  int capacity = 0;

  ~Harness() {
    laser.reset();
    if (pf) {pf_free(pf);}
    if (map) {map_free(map);}
    delete[] ranges;
  }
};

// Random poses for augmented MCL (used only when alpha_slow, alpha_fast > 0): a free cell.
pf_vector_t uniform_pose(void * arg) {
  map_t * map = static_cast<map_t *>(arg);
  pf_vector_t p;
  for (;;) {
    p.v[0] = map->origin_x + (drand48() - 0.5) * map->size_x * map->scale;
    p.v[1] = map->origin_y + (drand48() - 0.5) * map->size_y * map->scale;
    p.v[2] = (drand48() * 2.0 - 1.0) * M_PI;
    int i = MAP_GXWX(map, p.v[0]);
    int j = MAP_GYWY(map, p.v[1]);
    if (MAP_VALID(map, i, j) && map->cells[MAP_INDEX(map, i, j)].occ_state == -1) {return p;}
  }
}

}  // namespace

extern "C" {

// occ: size_x * size_y row-major cells, ROS values (0 free, 100 occupied, else unknown), the
// grid's lower-left corner at (origin_x, origin_y). model 0: beam model, 1: likelihood field.
void * nav2_create(
  int model, int particles, const signed char * occ, int size_x, int size_y, double scale,
  double origin_x, double origin_y, const double * laser /* z_hit z_short z_max z_rand
  sigma_hit lambda_short chi_outlier max_occ_dist */, int max_beams, const double * alphas /* 5 */,
  double alpha_slow, double alpha_fast, const double * pose /* x y theta */, double variance,
  long seed)
{
  srand48(seed);
  auto * h = new Harness();
  h->map = map_alloc();
  h->map->size_x = size_x;
  h->map->size_y = size_y;
  h->map->scale = scale;
  // nav2's map origin is the centre of the grid
  h->map->origin_x = origin_x + (size_x / 2) * scale;
  h->map->origin_y = origin_y + (size_y / 2) * scale;
  h->map->cells = static_cast<map_cell_t *>(malloc(sizeof(map_cell_t) * size_x * size_y));
  for (int i = 0; i < size_x * size_y; i++) {
    h->map->cells[i].occ_state = occ[i] == 0 ? -1 : (occ[i] == 100 ? 1 : 0);
  }
  if (model == 0) {
    h->laser = std::make_unique<BeamModel>(
      laser[0], laser[1], laser[2], laser[3], laser[4], laser[5], laser[6], max_beams, h->map);
  } else {
    map_update_cspace(h->map, laser[7]);
    h->laser = std::make_unique<LikelihoodFieldModel>(
      laser[0], laser[3], laser[4], laser[7], max_beams, h->map);
  }
  pf_vector_t laser_pose{};  // the scan is given in the robot's frame
  h->laser->SetLaserPose(laser_pose);
  h->motion.initialize(alphas[0], alphas[1], alphas[2], alphas[3], alphas[4]);
  h->pf = pf_alloc(particles, particles, alpha_slow, alpha_fast, uniform_pose);
  pf_vector_t mean{};
  pf_matrix_t cov = pf_matrix_zero();
  for (int k = 0; k < 3; k++) {
    mean.v[k] = pose[k];
    cov.m[k][k] = variance;
  }
  pf_init(h->pf, mean, cov);
  return h;
}

// One update with the scan (count ranges and angles, laser frame) at odometry pose odom.
// sensor_only: the sensor update alone (no motion, no resampling).
void nav2_update(void * handle, const double * ranges, const double * angles, int count,
  double range_max, const double * odom, int sensor_only)
{
  auto * h = static_cast<Harness *>(handle);
  pf_vector_t pose{};
  for (int k = 0; k < 3; k++) {pose.v[k] = odom[k];}
  if (!h->moved) {
    h->odom = pose;
    h->moved = true;
  }
  if (!sensor_only) {
    pf_vector_t delta{};
    delta.v[0] = pose.v[0] - h->odom.v[0];
    delta.v[1] = pose.v[1] - h->odom.v[1];
    delta.v[2] = atan2(sin(pose.v[2] - h->odom.v[2]), cos(pose.v[2] - h->odom.v[2]));
    h->motion.odometryUpdate(h->pf, pose, delta);
  }
  if (count > h->capacity) {
    delete[] h->ranges;
    h->ranges = new double[count][2];
    h->capacity = count;
  }
  for (int i = 0; i < count; i++) {
    h->ranges[i][0] = ranges[i];
    h->ranges[i][1] = angles[i];
  }
  LaserData data;
  data.laser = h->laser.get();
  data.range_count = count;
  data.range_max = range_max;
  data.ranges = h->ranges;
  h->laser->sensorUpdate(h->pf, &data);
  data.ranges = nullptr;  // owned by the harness
  if (!sensor_only) {pf_update_resample(h->pf, h->map);}
  h->odom = pose;
}

// The filter's mean pose (x, y, theta) into out.
void nav2_mean(void * handle, double * out)
{
  auto * h = static_cast<Harness *>(handle);
  pf_sample_set_t * set = h->pf->sets + h->pf->current_set;
  for (int k = 0; k < 3; k++) {out[k] = set->mean.v[k];}
}

void nav2_free(void * handle) {delete static_cast<Harness *>(handle);}

}  // extern "C"
