// MPI session and dynamic scheduling (include/wiresim/mpi.hpp).
#include "wiresim/mpi.hpp"

#include <mpi.h>

#include <chrono>
#include <cstdlib>
#include <stdexcept>
#include <utility>

namespace wiresim::mpi {

namespace {

constexpr int kRequest = 1;  // {finished index or -1, failed 0/1}: give me work
constexpr int kReply = 2;    // next index, or -1
constexpr int kDone = 3;     // this rank asks for nothing more

void check(int rc, const char* call) {
  if (rc != MPI_SUCCESS) {
    char text[MPI_MAX_ERROR_STRING];
    int len = 0;
    MPI_Error_string(rc, text, &len);
    throw std::runtime_error(std::string(call) + " failed: " + std::string(text, len));
  }
}

// Waits for a request by polling (MPI_Wait would spin a core at 100 %).
void wait_polling(MPI_Request& request, MPI_Status* status = MPI_STATUS_IGNORE) {
  for (;;) {
    int flag = 0;
    check(MPI_Test(&request, &flag, status), "MPI_Test");
    if (flag) return;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
}

}  // namespace

bool launched_by_mpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "MPI_LOCALNRANKS"})
    if (std::getenv(v)) return true;
  return false;
}

Session::Session(int& argc, char**& argv) {
  int provided = 0;
  check(MPI_Init_thread(&argc, &argv, MPI_THREAD_SERIALIZED, &provided), "MPI_Init_thread");
  if (provided < MPI_THREAD_SERIALIZED) {
    MPI_Finalize();
    throw std::runtime_error("the MPI library does not provide MPI_THREAD_SERIALIZED");
  }
  check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
  check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "MPI_Comm_size");
}

Session::~Session() { MPI_Finalize(); }

void Session::barrier() const {
  std::lock_guard lock(mutex_);
  MPI_Request r;
  check(MPI_Ibarrier(MPI_COMM_WORLD, &r), "MPI_Ibarrier");
  wait_polling(r);
}

namespace {

// Broadcasts a contiguous container from `root`: its size, then its elements (of MPI type
// `type`), each with a non-blocking call that the caller's thread polls (wait_polling).
template <class Container>
Container broadcast_container(Container value, MPI_Datatype type, int root) {
  long long n = static_cast<long long>(value.size());
  MPI_Request r;
  check(MPI_Ibcast(&n, 1, MPI_LONG_LONG, root, MPI_COMM_WORLD, &r), "MPI_Ibcast");
  wait_polling(r);
  value.resize(static_cast<std::size_t>(n));
  if (n > 0) {
    check(MPI_Ibcast(value.data(), static_cast<int>(n), type, root, MPI_COMM_WORLD, &r),
          "MPI_Ibcast");
    wait_polling(r);
  }
  return value;
}

}  // namespace

std::string Session::broadcast(std::string value, int root) const {
  std::lock_guard lock(mutex_);
  return broadcast_container(std::move(value), MPI_CHAR, root);
}

std::vector<int> Session::broadcast(std::vector<int> value, int root) const {
  std::lock_guard lock(mutex_);
  return broadcast_container(std::move(value), MPI_INT, root);
}

void Session::abort(int code) const {
  MPI_Abort(MPI_COMM_WORLD, code);
  std::abort();  // MPI_Abort does not return
}

WorkQueue::WorkQueue(const Session& session, std::vector<int> order, Progress progress)
    : session_(session), order_(std::move(order)), progress_(std::move(progress)) {
  if (session_.rank() != 0) order_.clear();
  if (session_.rank() == 0 && session_.size() > 1) server_ = std::thread([this] { serve(); });
}

WorkQueue::~WorkQueue() {
  try {
    close();
  } catch (...) {
  }
}

int WorkQueue::take(int finished, bool failed) {
  if (finished >= 0) {
    ++completed_;
    failed_ += failed ? 1 : 0;
    if (progress_) progress_(completed_, failed_);
  }
  return position_ < order_.size() ? order_[position_++] : -1;
}

int WorkQueue::next(int finished, bool failed) {
  if (session_.rank() == 0) {
    std::lock_guard lock(mutex_);
    return take(finished, failed);
  }
  std::lock_guard lock(session_.lock());  // one request in flight per rank: its reply is ours
  long long msg[2] = {finished, failed ? 1 : 0};
  long long reply = -1;
  check(MPI_Send(msg, 2, MPI_LONG_LONG, 0, kRequest, MPI_COMM_WORLD), "MPI_Send");
  MPI_Request r;
  check(MPI_Irecv(&reply, 1, MPI_LONG_LONG, 0, kReply, MPI_COMM_WORLD, &r), "MPI_Irecv");
  wait_polling(r);
  return static_cast<int>(reply);
}

void WorkQueue::serve() {
  // The only thread of rank 0 that calls MPI while the queue is open (MPI_THREAD_SERIALIZED).
  int open_ranks = session_.size() - 1;
  while (open_ranks > 0) {
    long long msg[2];
    MPI_Request r;
    MPI_Status status;
    check(MPI_Irecv(msg, 2, MPI_LONG_LONG, MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &r),
          "MPI_Irecv");
    wait_polling(r, &status);
    if (status.MPI_TAG == kDone) {
      --open_ranks;
      continue;
    }
    long long reply;
    {
      std::lock_guard lock(mutex_);
      reply = take(static_cast<int>(msg[0]), msg[1] != 0);
    }
    check(MPI_Send(&reply, 1, MPI_LONG_LONG, status.MPI_SOURCE, kReply, MPI_COMM_WORLD),
          "MPI_Send");
  }
}

void WorkQueue::close() {
  if (closed_) return;
  closed_ = true;
  if (session_.rank() == 0) {
    if (server_.joinable()) server_.join();
    return;
  }
  std::lock_guard lock(session_.lock());
  long long msg[2] = {-1, 0};
  check(MPI_Send(msg, 2, MPI_LONG_LONG, 0, kDone, MPI_COMM_WORLD), "MPI_Send");
}

}  // namespace wiresim::mpi
