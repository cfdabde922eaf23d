-- Hands out one job under a lease. Sessions with queued jobs take turns
-- (round robin over the ring), and each turn takes that session's
-- highest-priority job: one session's flood cannot starve another.
-- ARGV: prefix, worker, lease ms. Returns {lease, payload} or false.
local P, worker, lease_ms = ARGV[1], ARGV[2], tonumber(ARGV[3])
local ring = P .. 'ring'
for _ = 1, redis.call('LLEN', ring) do
  local s = redis.call('LMOVE', ring, ring, 'LEFT', 'RIGHT')
  local q = P .. 'q:' .. s
  local top = redis.call('ZPOPMAX', q)
  if redis.call('ZCARD', q) == 0 then
    redis.call('LREM', ring, 0, s)
    redis.call('SREM', P .. 'ringset', s)
  end
  if #top > 0 then
    local id = s .. ':' .. top[1]
    local payload = redis.call('HGET', P .. 'job', id)
    redis.call('HDEL', P .. 'job', id)
    local generation = redis.call('HGET', P .. 'jobgen', id)
    redis.call('HDEL', P .. 'jobgen', id)
    if payload then
      local lease = id .. ':' .. redis.call('INCR', P .. 'leases')
      local t = redis.call('TIME')
      local now = tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
      redis.call('ZADD', P .. 'inflight', now + lease_ms, lease)
      redis.call('HSET', P .. 'held', lease, payload)
      redis.call('HSET', P .. 'heldprio', lease, top[2])
      redis.call('HSET', P .. 'holder', lease, worker)
      redis.call('HSET', P .. 'leased', id, lease)
      if generation then redis.call('HSET', P .. 'leasedgen', lease, generation) end
      return {lease, payload}
    end
  end
end
return false
