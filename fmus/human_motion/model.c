/*
 * Behaviour model of the human operator's hand.
 *
 * Phases follow 001 Table 1 (stand-by, moving, disassembling, finished); the
 * choice of the stand-by point after a task follows the movement-intention
 * rules of 000 Sec. III-A (Case I: away from a close robot; Case II: toward
 * the mean direction of the unfinished tasks).  Reaching moves are
 * minimum-jerk (Flash and Hogan, 1985).  README.md has the full description.
 *
 * Time is never accumulated inside the model: phases store absolute start
 * times and durations, and positions are evaluated as functions of the step's
 * end time, so every event (arrival, end of work) lands on its exact instant
 * whatever the communication step size.
 */
#include "model.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#define PI 3.14159265358979323846
/* Below this length a direction is undefined. */
#define EPS_LEN 1e-9
/* Moves shorter than this many seconds complete at once. */
#define EPS_TIME 1e-9
/* A retarget from a moving hand gets this much extra time per unit of
 * (current speed / mean speed), so the quintic brakes instead of snapping. */
#define RETARGET_EXTRA_S 0.5

void model_defaults(Model *m) {
    memset(m, 0, sizeof(*m));
    m->hand_speed = 0.10; /* 001 Table 6: 10 cm/s */
    m->x0 = 0.75;
    m->y0 = 0.0;
    m->z0 = 0.10;
    m->sr1 = 0.15; /* 001 Table 6 */
    m->sr2 = 0.25; /* 001 Table 6, i.e. k_s = 5/3 in 001 Eq. (1) */
    m->comfort_distance = 0.30;
    m->standby_distance = 0.08;
    m->standby_lift = 0.03;
    m->direction_noise = 5.0 * PI / 180.0;
    m->offscript_probability = 0.04;
    m->work_time_sigma = 0.10;
    m->standby_distance_sigma = 0.15;
    m->speed_sigma = 0.0;
    m->ws_min[0] = -0.30;
    m->ws_min[1] = -0.90;
    m->ws_min[2] = 0.0;
    m->ws_max[0] = 1.30;
    m->ws_max[1] = 0.90;
    m->ws_max[2] = 1.00;
    m->seed = 1;

    m->target[0] = 0.75;
    m->target[1] = 0.0;
    m->target[2] = 0.10;
    m->work_time = 6.0; /* 001 Table 6: human, normal screw */
    m->robot[0] = 0.30;
    m->robot[1] = -0.25;
    m->robot[2] = 0.30;
    m->hint[0] = 0.0;
    m->hint[1] = 0.0;
    m->command = 0;
    m->condition = 0;
}

const char *model_check_parameters(const Model *m) {
    if (!(m->hand_speed > 0.0)) return "hand_speed must be > 0";
    if (!(m->sr1 > 0.0)) return "sr1 must be > 0";
    if (!(m->sr2 >= m->sr1)) return "sr2 must be >= sr1 (001 Eq. 1: k_s > 1)";
    for (int i = 0; i < 3; i++) {
        if (!(m->ws_min[i] < m->ws_max[i])) return "workspace: ws_*_min must be < ws_*_max";
    }
    if (m->ws_min[2] < 0.0) return "ws_z_min must be >= 0 (the table top)";
    if (m->x0 < m->ws_min[0] || m->x0 > m->ws_max[0] || m->y0 < m->ws_min[1] || m->y0 > m->ws_max[1] ||
        m->z0 < m->ws_min[2] || m->z0 > m->ws_max[2]) {
        return "the initial hand position (x0, y0, z0) lies outside the workspace box";
    }
    return NULL;
}

static double clampd(double v, double lo, double hi) {
    return v < lo ? lo : (v > hi ? hi : v);
}

static void clamp_to_workspace(const Model *m, double p[3]) {
    for (int i = 0; i < 3; i++) p[i] = clampd(p[i], m->ws_min[i], m->ws_max[i]);
}

int32_t model_sector(double angle_rad) {
    double deg = fmod(angle_rad * (180.0 / PI) + 22.5, 360.0);
    if (deg < 0.0) deg += 360.0;
    int32_t k = (int32_t)floor(deg / 45.0);
    return (k < 0 || k > 7) ? 0 : k;
}

/* Mean-preserving lognormal factor exp(sigma*z - sigma^2/2): E = 1, so the
 * nominal values stay the expected ones. */
static double lognormal_factor(double sigma, double z) {
    return exp(sigma * z - 0.5 * sigma * sigma);
}

static void update_outputs(Model *m) {
    static const int32_t state_of_phase[] = {STATE_STANDBY, STATE_MOVING, STATE_DISASSEMBLING, STATE_FINISHED,
                                             STATE_MOVING};
    m->state = state_of_phase[m->phase];
    /* 001 Sec. 3.1.2: SR2 only while both hands work on a rusted screw. */
    m->safety_range = (m->phase == PHASE_WORK && m->task_rusted) ? m->sr2 : m->sr1;
    m->hand_speed_now = sqrt(m->vel[0] * m->vel[0] + m->vel[1] * m->vel[1] + m->vel[2] * m->vel[2]);
    /* The instant the current phase ends without a new command: a master may take one long step up to
     * it (the model is exact whatever the step size) and land on it. */
    if (m->phase == PHASE_REACH || m->phase == PHASE_DRIFT || m->phase == PHASE_RETREAT) {
        m->next_event_s = m->move_t0 + m->move_T;
    } else if (m->phase == PHASE_WORK) {
        m->next_event_s = m->work_end;
    } else {
        m->next_event_s = NO_EVENT_S;
    }
}

void model_initialize(Model *m, double start_time) {
    prng_seed(&m->rng, m->seed);
    m->hand[0] = m->x0;
    m->hand[1] = m->y0;
    m->hand[2] = m->z0;
    clamp_to_workspace(m, m->hand);
    memset(m->vel, 0, sizeof(m->vel));
    memset(m->acc, 0, sizeof(m->acc));
    memcpy(m->standby, m->hand, sizeof(m->standby));
    memcpy(m->move_goal, m->hand, sizeof(m->move_goal));
    memcpy(m->task_target, m->hand, sizeof(m->task_target));
    m->time = start_time;
    m->phase = PHASE_IDLE;
    m->prev_command = 0;
    m->tasks_done = 0;
    m->task_rusted = 0;
    m->task_work = 0.0;
    m->move_t0 = start_time;
    m->move_T = 0.0;
    m->work_end = start_time;
    m->standby_direction = 0;
    m->standby_intended = 0;
    m->standby_count = 0;
    m->standby_offscript = 0;
    m->standby_rule = RULE_NONE;
    memset(m->coef, 0, sizeof(m->coef));
    update_outputs(m);
}

/* Quintic from the current (p, v, a) to rest at `goal` in T seconds.  With
 * v = a = 0 it is the minimum-jerk profile x = x0 + D (10 s^3 - 15 s^4 + 6 s^5),
 * s = tau / T, whose peak speed is 1.875 D / T at s = 1/2. */
static void start_move(Model *m, double t0, const double goal[3], double T) {
    m->move_t0 = t0;
    m->move_T = T < EPS_TIME ? 0.0 : T;
    memcpy(m->move_goal, goal, sizeof(m->move_goal));
    for (int i = 0; i < 3; i++) {
        const double p0 = m->hand[i], v0 = m->vel[i], a0 = m->acc[i];
        double *c = m->coef[i];
        c[0] = p0;
        c[1] = v0;
        c[2] = 0.5 * a0;
        if (m->move_T > 0.0) {
            const double D = goal[i] - p0, T1 = m->move_T, T2 = T1 * T1, T3 = T2 * T1;
            c[3] = (20.0 * D - 12.0 * v0 * T1 - 3.0 * a0 * T2) / (2.0 * T3);
            c[4] = (-30.0 * D + 16.0 * v0 * T1 + 3.0 * a0 * T2) / (2.0 * T3 * T1);
            c[5] = (12.0 * D - 6.0 * v0 * T1 - a0 * T2) / (2.0 * T3 * T2);
        } else {
            c[3] = c[4] = c[5] = 0.0;
        }
    }
}

static void eval_move(Model *m, double t) {
    const double tau = clampd(t - m->move_t0, 0.0, m->move_T);
    for (int i = 0; i < 3; i++) {
        const double *c = m->coef[i];
        m->hand[i] = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
        m->vel[i] = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
        m->acc[i] = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
    }
}

static double norm3(const double v[3]) {
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/* Duration of a move of length D at mean speed `speed`, lengthened when the
 * hand is already moving (see RETARGET_EXTRA_S). */
static double move_duration(const Model *m, const double goal[3], double speed) {
    const double d[3] = {goal[0] - m->hand[0], goal[1] - m->hand[1], goal[2] - m->hand[2]};
    return norm3(d) / speed + RETARGET_EXTRA_S * norm3(m->vel) / speed;
}

/* 000 Sec. III-A: pick the stand-by point after leaving the hand's current
 * position, store it in the outputs and return it in `goal`. */
static void choose_standby(Model *m, double goal[3]) {
    const double *p = m->hand;
    const double away[3] = {p[0] - m->robot[0], p[1] - m->robot[1], p[2] - m->robot[2]};
    const double away_xy = hypot(away[0], away[1]);
    const double hint_len = hypot(m->hint[0], m->hint[1]);
    double angle;
    int32_t rule;
    if (norm3(away) < m->comfort_distance && away_xy > EPS_LEN) {
        /* 000 Case I: direction ~ (angle of the robot seen from the hand) + pi. */
        angle = atan2(away[1], away[0]);
        rule = RULE_AWAY_FROM_ROBOT;
    } else if (hint_len > EPS_LEN) {
        /* 000 Case II: mean direction of the unfinished tasks, given by the master. */
        angle = atan2(m->hint[1], m->hint[0]);
        rule = RULE_TOWARD_HINT;
    } else if (away_xy > EPS_LEN) {
        /* Nothing left to prepare for: step back from the robot. */
        angle = atan2(away[1], away[0]);
        rule = RULE_NO_TASKS_LEFT;
    } else {
        angle = atan2(m->y0 - p[1], m->x0 - p[0]);
        rule = RULE_NO_TASKS_LEFT;
    }
    /* A fixed number of draws per stand-by move keeps the stream aligned. */
    const double z_heading = prng_gauss(&m->rng);
    const double u_offscript = prng_uniform(&m->rng);
    const double u_offset = prng_uniform(&m->rng);
    const double z_distance = prng_gauss(&m->rng);

    double heading = angle + m->direction_noise * z_heading;
    const int32_t offscript = u_offscript < m->offscript_probability;
    if (offscript) {
        /* 000 Case II rounds 5, 7, 9: the operator ends up one to four
         * directions away from the rule; 45..180 deg always leaves the
         * intended sector. */
        const double sign = u_offset < 0.5 ? -1.0 : 1.0;
        const double frac = u_offset < 0.5 ? 2.0 * u_offset : 2.0 * u_offset - 1.0;
        heading = angle + sign * (0.25 * PI + frac * 0.75 * PI);
    }
    const double r = m->standby_distance * lognormal_factor(m->standby_distance_sigma, z_distance);
    goal[0] = p[0] + r * cos(heading);
    goal[1] = p[1] + r * sin(heading);
    goal[2] = p[2] + m->standby_lift;
    clamp_to_workspace(m, goal);

    const double dx = goal[0] - p[0], dy = goal[1] - p[1];
    memcpy(m->standby, goal, sizeof(m->standby));
    m->standby_direction = hypot(dx, dy) > EPS_LEN ? model_sector(atan2(dy, dx)) : model_sector(heading);
    m->standby_intended = model_sector(angle);
    m->standby_offscript = offscript;
    m->standby_rule = rule;
    m->standby_count += 1;
}

static void start_task(Model *m, double t) {
    memcpy(m->task_target, m->target, sizeof(m->task_target));
    m->task_rusted = m->condition == 1;
    const double z_work = prng_gauss(&m->rng);
    const double z_speed = prng_gauss(&m->rng);
    m->task_work = m->work_time * lognormal_factor(m->work_time_sigma, z_work);
    const double speed = m->hand_speed * lognormal_factor(m->speed_sigma, z_speed);
    double goal[3] = {m->target[0], m->target[1], m->target[2]};
    clamp_to_workspace(m, goal);
    const double T = move_duration(m, goal, speed);
    m->phase = PHASE_REACH;
    start_move(m, t, goal, T);
}

static void start_retreat(Model *m, double t) {
    double goal[3];
    choose_standby(m, goal);
    const double T = move_duration(m, goal, m->hand_speed);
    m->phase = PHASE_RETREAT;
    start_move(m, t, goal, T);
}

static void start_step_aside(Model *m, double t) {
    memcpy(m->task_target, m->target, sizeof(m->task_target));
    double goal[3] = {m->target[0], m->target[1], m->target[2]};
    clamp_to_workspace(m, goal);
    m->phase = PHASE_RETREAT;
    start_move(m, t, goal, move_duration(m, goal, m->hand_speed));
}

static void apply_command(Model *m, double t) {
    const int32_t cmd = m->command;
    if (cmd == 1) {
        const int changed = m->target[0] != m->task_target[0] || m->target[1] != m->task_target[1] ||
                            m->target[2] != m->task_target[2];
        if (m->prev_command != 1 || changed) start_task(m, t);
    } else if (cmd == 3) {
        /* Step aside to the target and rest there (no work, not counted): the
         * master clears the robot's way in a sequential cell. */
        const int changed = m->target[0] != m->task_target[0] || m->target[1] != m->task_target[1] ||
                            m->target[2] != m->task_target[2];
        if (m->prev_command != 3 || changed) start_step_aside(m, t);
    } else if (cmd == 2 && m->prev_command != 2) {
        /* Abandon a reach or unfinished work; a hand already resting or
         * drifting to stand-by keeps doing so. */
        if (m->phase == PHASE_REACH || m->phase == PHASE_WORK) start_retreat(m, t);
    }
    m->prev_command = cmd;
}

static void arrive(Model *m, double t) {
    memcpy(m->hand, m->move_goal, sizeof(m->hand));
    memset(m->vel, 0, sizeof(m->vel));
    memset(m->acc, 0, sizeof(m->acc));
    if (m->phase == PHASE_REACH) {
        m->phase = PHASE_WORK;
        m->work_end = t + m->task_work;
    } else {
        m->phase = PHASE_IDLE;
    }
}

static void finish_work(Model *m, double t) {
    m->tasks_done += 1;
    double goal[3];
    choose_standby(m, goal);
    m->phase = PHASE_DRIFT;
    start_move(m, t, goal, move_duration(m, goal, m->hand_speed));
}

void model_step(Model *m, double t, double h) {
    const double t_end = t + h;
    apply_command(m, t);
    /* At most reach -> work -> drift -> idle without new commands. */
    for (int guard = 0; guard < 8; guard++) {
        if (m->phase == PHASE_REACH || m->phase == PHASE_DRIFT || m->phase == PHASE_RETREAT) {
            const double t_arrive = m->move_t0 + m->move_T;
            if (t_arrive > t_end) break;
            arrive(m, t_arrive);
        } else if (m->phase == PHASE_WORK) {
            if (m->work_end > t_end) break;
            finish_work(m, m->work_end);
        } else {
            break;
        }
    }
    if (m->phase == PHASE_REACH || m->phase == PHASE_DRIFT || m->phase == PHASE_RETREAT) {
        eval_move(m, t_end);
        clamp_to_workspace(m, m->hand);
    }
    m->time = t_end;
    update_outputs(m);
}
