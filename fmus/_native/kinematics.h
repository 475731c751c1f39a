/* Each drive's kinematics once (docs/models.md §2, §6, §7, §8; wmr_fmu.models.*.forward / .inverse):
 * forward maps wheel speeds [rad/s] (or the steered inputs) to the body twist (v_x forward [m/s],
 * v_y left [m/s], omega [rad/s]); inverse maps the twist back. The drive FMU, its odometry
 * (wheel travels over a step in place of speeds, displacements out) and the Trajectory call
 * these, so the three cannot drift apart. Pure functions of their arguments. */
#ifndef WMR_KINEMATICS_H
#define WMR_KINEMATICS_H

/* np.clip(alpha, -alpha_max, alpha_max) */
double wmr_saturate(double alpha, double alpha_max);

/* §2 differential drive, wheel separation L: v = r (w_L + w_R)/2, omega = r (w_R - w_L)/L */
void wmr_diffdrive_forward(double r, double L, double w_L, double w_R, double *v, double *omega);
/* §2: w_L = (v - omega L/2)/r, w_R = (v + omega L/2)/r (also a tricycle's or car's rear axle, L = track) */
void wmr_diffdrive_inverse(double r, double L, double v, double omega, double *w_L, double *w_R);

/* §8 tracked with slip: track ICRs y_l = -y_r = chi B/2, vehicle ICR x_v, track speeds V = r w:
 * omega = (V_R - V_L)/(y_l - y_r), v_x = (V_R y_l - V_L y_r)/(y_l - y_r), v_y = -x_v omega */
void wmr_tracked_forward(double r, double B, double chi, double x_v, double w_L, double w_R,
                         double *v_x, double *v_y, double *omega);
/* §8 (Tracked.inverse): w_L,R = (v_x -/+ omega chi B/2)/r */
void wmr_tracked_inverse(double r, double B, double chi, double v_x, double omega, double *w_L, double *w_R);

/* §8 Mecanum, 45° rollers, k = l_x + l_y, wheels w[] = FL, FR, RL, RR:
 * v_x = r/4 (FL + FR + RL + RR), v_y = r/4 (-FL + FR + RL - RR), omega = r/(4k) (-FL + FR - RL + RR) */
void wmr_mecanum_forward(double r, double l_x, double l_y, const double w[4], double *v_x, double *v_y, double *omega);
/* §8: FL = (v_x - v_y - k omega)/r, FR = (v_x + v_y + k omega)/r, RL = (v_x + v_y - k omega)/r,
 * RR = (v_x - v_y + k omega)/r */
void wmr_mecanum_inverse(double r, double l_x, double l_y, double v_x, double v_y, double omega, double w[4]);
/* §8 the same inverse as the matrix W (w = W nu): rows [1, -1, -k], [1, 1, k], [1, 1, -k], [1, -1, k] over r */
void wmr_mecanum_jacobian(double r, double l_x, double l_y, double W[4][3]);

/* §8 three omni wheels (omni.Omni.J): row i of W, (-sin th_i, cos th_i, R_b)/r with
 * th_i = theta_0 + 2 pi i/3, maps the body twist to the wheel speeds */
void wmr_omni3_jacobian(double theta_0, double R_b, double r, double W[3][3]);
/* §8: the twist from three wheel speeds, W^-1 w */
void wmr_omni3_forward(double theta_0, double R_b, double r, const double w[3], double *v_x, double *v_y, double *omega);
/* §8: w = W nu */
void wmr_omni3_inverse(double theta_0, double R_b, double r, double v_x, double v_y, double omega, double w[3]);

/* w_k = W_k0 v_x + W_k1 v_y + W_k2 omega for the n rows of a wheel Jacobian */
void wmr_wheel_speeds(const double (*W)[3], int n, double v_x, double v_y, double omega, double *w);

/* §6 front-driven bicycle, steered wheel speed v_s [m/s]: v = v_s cos alpha, omega = v_s sin(alpha)/d */
void wmr_bicycle_front_forward(double v_s, double alpha, double d, double *v, double *omega);
/* §6 (BicycleFront.inverse): v_s = sgn(v) hypot(v, d omega), alpha = atan2(sgn(v) d omega, sgn(v) v), sgn(0) = 1 */
void wmr_bicycle_front_inverse(double d, double v, double omega, double *v_s, double *alpha);
/* §6 rear-driven bicycle (and §7 the car on its mean angle): v = v_r, omega = v_r tan(alpha)/d,
 * alpha limited to +-alpha_max */
void wmr_bicycle_rear_forward(double v_r, double alpha, double alpha_max, double d, double *v, double *omega);
/* §6 (BicycleRear.inverse): v_r = v, alpha = clip(atan2(sgn(v) d omega, |v|), +-alpha_max) */
void wmr_bicycle_rear_inverse(double d, double alpha_max, double v, double omega, double *v_r, double *alpha);
/* §6 steering-rate input along a path of curvature rate kappa_dot [1/(m s)]:
 * alpha = atan(d omega/v), gamma = d kappa_dot/(1 + (d omega/v)²) */
void wmr_bicycle_steer_rate_inverse(double d, double v, double omega, double kappa_dot, double *alpha, double *gamma);

/* §6 tricycle or bicycle by its driven wheel: drive 1 = front (v_s at the steered wheel),
 * 2 = rear (v_s at the rear-axle midpoint, alpha limited) */
enum { WMR_DRIVE_FRONT = 1, WMR_DRIVE_REAR = 2 };
void wmr_steered_forward(int drive, double v_s, double alpha, double alpha_max, double d, double *v, double *omega);
void wmr_steered_inverse(int drive, double d, double alpha_max, double v, double omega, double *v_s, double *alpha);

/* §7 Ackermann front wheel angles for the mean angle alpha (already limited), t = tan alpha:
 * alpha_L,R = atan2(d t, d -/+ l t/2) */
void wmr_ackermann_angles(double alpha, double d, double l, double *alpha_L, double *alpha_R);
/* §7 (Ackermann.wheel_speeds) at speed v, yaw rate omega: rear (v -/+ omega l/2)/r,
 * front sign(v) hypot(v -/+ omega l/2, omega d)/r; w[] = RL, RR, FL, FR */
void wmr_ackermann_wheel_speeds(double v, double omega, double d, double l, double r, double w[4]);
/* §7 (Ackermann.inverse): the rear bicycle's limited angle, and the wheel speeds at the yaw rate
 * v tan(alpha)/d that angle gives */
void wmr_ackermann_inverse(double d, double l, double r, double alpha_max, double v, double omega,
                           double *alpha, double w[4]);

#endif
